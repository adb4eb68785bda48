"""Benchmark suite files: a base config, world cases, seeds and named variants -> episodes.

    name: standard
    base: ../configs/default.yaml          # relative to this file
    set: [run.max_time_s=60]               # overrides for every episode (optional)
    seeds: 10                              # 10 -> 0..9; or a list [0, 3, 7]; or {start: 100, count: 10}
    cases:
      - {name: t, family: t-intersection, world: {random_obstacles: 2, obstacles: []}}
      - {name: dead-end, family: dead-end, expect: stop, seeds: 5}
    variants:                              # name -> overrides (the first is the paired baseline)
      default: []
      rrtstar: ["planner={type: rrtstar}"] # a whole section, as with --set
      paper: {planner: {type: primitives, preset: paper-hardware}, recoveries: []}

An episode is (case, variant, seed). Its config is the base config with, in order: the suite's
``set``, the case's world (keys of ``vehicle.world`` replaced, family included), the case's
``set``, the variant's overrides, then ``seed``. Errors are one line: ``FILE: key: expected``.

Names (the suite's, each case's, each variant's) become folder names (``runs/bench-NAME``,
``--keep-runs``' ``runs/CASE/VARIANT/``): each must be one path component of letters, digits and
``_.+-`` (no ``/``, no ``..``, not absolute). A suite is bounded: at most ``MAX_SEEDS`` seeds a
case, ``MAX_CONFIGS`` (case, variant) pairs and ``MAX_EPISODES`` episodes (a typo such as
``seeds: 1000000`` is refused in one line instead of filling memory and a 56 MB suite.json).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Literal, Optional, Sequence, TypeGuard, Union

from pydantic import Field, field_validator

from ..config import Strict, apply_overrides, load_yaml, resolve_config, validate_model
from ..errors import ConfigError
from ..plugins import PluginRegistry

Overrides = Union[list[str], dict[str, object]]


# Bounds of one suite (issue 24 N33). A 10,000-episode sweep is well inside them; past them a suite
# is a typo or belongs split in several (each config is validated before flying: MAX_CONFIGS
# resolutions; the manifest lists every episode).
MAX_SEEDS = 100_000
MAX_EPISODES = 100_000
MAX_CONFIGS = 2_000
MAX_NAME_LENGTH = 100


class Seeds(Strict):
    start: int = Field(0, ge=0)
    count: int = Field(ge=1)


SeedSpec = Union[int, list[int], Seeds]


def _seed_list(spec: SeedSpec) -> list[int]:
    if isinstance(spec, Seeds):
        return list(range(spec.start, spec.start + spec.count))
    if isinstance(spec, int):
        return list(range(spec))
    return list(spec)


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_seeds(value: object) -> SeedSpec:
    """Before parsing: a positive count, a list of distinct non-negative integers, or {start, count}."""
    expected = "expected a seed count (10), a list of seeds ([0, 4, 9]) or {start: 100, count: 10}"
    too_many = f"at most {MAX_SEEDS} seeds a case"
    if isinstance(value, dict):
        count, start = value.get("count"), value.get("start", 0)
        if set(value) - {"start", "count"} or not _is_int(count) or not _is_int(start) or count < 1 or start < 0:
            raise ValueError(f"{expected} (count >= 1, start >= 0)")
        if count > MAX_SEEDS:
            raise ValueError(f"{too_many} (count)")
        return Seeds(start=start, count=count)
    if isinstance(value, bool) or not isinstance(value, (int, list)):
        raise ValueError(expected)
    if isinstance(value, int) and value < 1:
        raise ValueError(f"{expected}; a count must be positive")
    if isinstance(value, int) and value > MAX_SEEDS:
        raise ValueError(too_many)
    if isinstance(value, list) and len(value) > MAX_SEEDS:
        raise ValueError(f"{too_many} ({len(value)} listed)")
    if isinstance(value, list):
        if not value or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in value):
            raise ValueError(f"{expected}; seeds are non-negative integers")
        if len(set(value)) != len(value):
            raise ValueError("seeds repeat")
    return value


class CaseModel(Strict):
    """One world case of a suite."""

    name: Optional[str] = Field(None, description="Unique case name (default: the family).")
    family: str = Field(description="Simulator world family (vehicle.world.family).")
    # Plain dicts as YAML gives them (dict[Any, Any] validates as the bare dict did; the keys are checked downstream).
    world: dict[Any, Any] = Field(default_factory=dict, description="vehicle.world keys replaced for this case.")
    set: Overrides = Field(default_factory=list, description="Further overrides for this case.")
    seeds: Optional[SeedSpec] = Field(None, description="This case's seeds (default: the suite's).")
    expect: Literal["goal", "stop"] = Field(
        "goal", description="goal: navigable; stop: the right outcome is a stop without collision (reported apart)."
    )

    @field_validator("seeds", mode="before")
    @classmethod
    def _valid_seeds(cls, value: object) -> Optional[SeedSpec]:
        return value if value is None else _check_seeds(value)


def _one_default_variant() -> dict[str, Overrides]:
    return {"default": []}


class SuiteModel(Strict):
    name: Optional[str] = Field(None, description="Suite name (default: the file stem).")
    description: str = ""
    base: str = Field(description="Base run config (YAML), relative to the suite file.")
    set: Overrides = Field(default_factory=list, description="Overrides for every episode.")
    seeds: SeedSpec = Field(description="Seeds of every case without its own.")
    cases: list[dict[Any, Any]] = Field(min_length=1, description="World cases (each validated as a CaseModel).")
    variants: dict[str, Overrides] = Field(default_factory=_one_default_variant)

    @field_validator("seeds", mode="before")
    @classmethod
    def _valid_seeds(cls, value: object) -> SeedSpec:
        return _check_seeds(value)

    @field_validator("variants")
    @classmethod
    def _some_variant(cls, value: dict[str, Overrides]) -> dict[str, Overrides]:
        if not value:
            raise ValueError("expected at least one variant, e.g. {default: []}")
        return value


@dataclass(frozen=True)
class Episode:
    """One (case, variant, seed) of a suite, with the overrides that make its config."""

    case: str
    family: str
    expect: str
    variant: str
    seed: int
    overrides: tuple[str, ...]
    # The same overrides in their layers (suite set, case world, case set, variant, seed): a later
    # layer may replace what an earlier one set; within one layer a key is given once.
    layers: tuple[tuple[str, ...], ...] = ()

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.case, self.variant, self.seed)


@dataclass(frozen=True)
class Case:
    name: str
    family: str
    expect: str
    overrides: tuple[str, ...]  # suite set, world, case set
    seeds: tuple[int, ...]
    layers: tuple[tuple[str, ...], ...] = ()  # the same three, apart


VARIANT_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
NAME_RULE = f"one folder name of letters, digits and _.+- starting with a letter or digit, at most {MAX_NAME_LENGTH} characters"


def is_safe_name(name: object) -> bool:
    """One path component that stays inside its folder: no separator, not '.' or '..', not absolute."""
    return isinstance(name, str) and len(name) <= MAX_NAME_LENGTH and bool(VARIANT_NAME.match(name))


def _check_name(name: str, where: str, what: str) -> str:
    if not is_safe_name(name):
        raise ConfigError(f"{where}: {name!r}: expected {NAME_RULE} ({what})")
    return name


@dataclass(frozen=True)
class Suite:
    """A validated suite: cases x variants x seeds. ``variant_sets``: name -> overrides, in order."""

    name: str
    source: Path
    base_path: Path
    base: dict[str, Any]
    cases: tuple[Case, ...]
    variant_sets: dict[str, tuple[str, ...]]

    @property
    def variants(self) -> tuple[str, ...]:
        return tuple(self.variant_sets)

    @property
    def episodes(self) -> tuple[Episode, ...]:
        return tuple(
            Episode(c.name, c.family, c.expect, v, seed, (*c.overrides, *sets, f"seed={seed}"),
                    (*(c.layers or (c.overrides,)), tuple(sets), (f"seed={seed}",)))
            for c in self.cases for v, sets in self.variant_sets.items() for seed in c.seeds
        )

    def check_size(self, where: str = "") -> None:
        """The suite's bounds: ``MAX_CONFIGS`` (case, variant) pairs, ``MAX_EPISODES`` episodes."""
        where = where or str(self.source)
        configs = len(self.cases) * len(self.variant_sets)
        episodes = sum(len(c.seeds) for c in self.cases) * len(self.variant_sets)
        shape = f"{len(self.cases)} cases x {len(self.variant_sets)} variants"
        if configs > MAX_CONFIGS:
            raise ConfigError(f"{where}: {shape} = {configs} configs; at most {MAX_CONFIGS} a suite: split it into several suites")
        if episodes > MAX_EPISODES:
            raise ConfigError(f"{where}: {episodes} episodes ({shape} x seeds); at most {MAX_EPISODES} a suite: "
                              "fewer seeds, or split it into several suites")

    def with_variants(self, specs: Optional[list[str]]) -> "Suite":
        """``--variant NAME`` keeps a variant of the suite; ``--variant "NAME:KEY=VALUE;KEY=VALUE"``
        adds one (``--set`` overrides separated by ';'). Given any, only those fly, in that order."""
        if not specs:
            return self
        chosen: dict[str, tuple[str, ...]] = {}
        for spec in specs:
            name, colon, rest = spec.partition(":")
            name = name.strip()
            if not is_safe_name(name):
                raise ConfigError(f"--variant {spec!r}: expected NAME or NAME:KEY=VALUE;KEY=VALUE (NAME: {NAME_RULE})")
            if name in chosen:
                raise ConfigError(f"--variant {name!r}: given twice")
            if colon:
                items = [t.strip() for t in rest.split(";") if t.strip()]
                chosen[name] = tuple(_override_strings(items, Path.cwd(), f"--variant {name}"))
            elif name in self.variant_sets:
                chosen[name] = self.variant_sets[name]
            else:
                raise ConfigError(f"--variant {name!r}: not in {self.source} (variants: {', '.join(self.variants)}); "
                                  f"define one with --variant \"{name}:KEY=VALUE;...\"")
        suite = replace(self, variant_sets=chosen)
        suite.check_size(f"{self.source} with --variant")
        return suite

    def config_data(self, episode: Episode) -> dict[str, Any]:
        """The episode's config as a dict (unvalidated), to resolve against ``base_path``'s folder."""
        return apply_layers(self.base, episode.layers or (episode.overrides,), f"{self.source}: {episode.case}/{episode.variant}")

    def check(self, registry: Optional[PluginRegistry] = None) -> None:
        """Validate every (case, variant) config (first seed) so a typo fails before any episode flies."""
        registry = registry if registry is not None else PluginRegistry()
        seen: set[tuple[str, str]] = set()
        for ep in self.episodes:
            if (ep.case, ep.variant) in seen:
                continue
            seen.add((ep.case, ep.variant))
            where = f"{self.source}: case {ep.case!r}, variant {ep.variant!r}"
            try:
                resolve_config(self.config_data(ep), registry, source=where, config_dir=self.base_path.parent)
            except ConfigError as exc:
                msg = str(exc)
                raise ConfigError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def apply_layers(base: dict[str, Any], layers: Iterable[Sequence[str]], source: str) -> dict[str, Any]:
    """The base config with each layer of overrides applied in turn (a later layer wins)."""
    data = base
    for layer in layers:
        if layer:
            data = apply_overrides(data, list(layer), source=source)
    return data if data is not base else apply_overrides(base, [], source=source)


# Keys whose relative string values are file paths: rebased onto the suite's folder.
def _is_path_key(key: str) -> bool:
    leaf = key.split(".")[-1]
    return leaf in ("path", "dir") or leaf.endswith("_path") or leaf.endswith("_dir")


def _rebase(key: str, value: object, suite_dir: Path) -> object:
    if isinstance(value, dict):
        return {k: _rebase(f"{key}.{k}", v, suite_dir) for k, v in value.items()}
    if isinstance(value, str) and _is_path_key(key) and not Path(value).expanduser().is_absolute():
        return str((suite_dir / Path(value).expanduser()).resolve())
    return value


def _override_strings(overrides: Overrides, suite_dir: Path, where: str) -> list[str]:
    """A list of ``KEY=VALUE`` strings or a mapping ``{dotted.key: value}`` -> KEY=VALUE strings."""
    items: list[tuple[str, object]]
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        items = []
        for item in overrides:
            if "=" not in item:
                raise ConfigError(f"{where}: {item!r}: expected KEY=VALUE, e.g. planner.min_clearance_m=0.3")
            key, _, text = item.partition("=")
            items.append((key.strip(), _yaml_value(text)))
    # JSON is YAML: apply_overrides parses it back to the same value.
    return [f"{k}={json.dumps(_rebase(k, v, suite_dir))}" for k, v in items]


def _yaml_value(text: str) -> object:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def load_suite(path: str | os.PathLike[str], registry: Optional[PluginRegistry] = None, check: bool = True) -> Suite:
    """Read and validate a suite file; ``check`` also validates every (case, variant) config
    (seed of the case's first episode) so a typo fails before any episode flies."""
    path = Path(path)
    data = load_yaml(path)
    suite_dir = path.resolve().parent
    try:
        model = validate_model(SuiteModel, data, "suite", suite_dir)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {str(exc).removeprefix('suite.')}") from None
    for key, items in (("cases", model.cases), ("variants", model.variants)):
        if len(items) > MAX_CONFIGS:
            raise ConfigError(f"{path}: {key}: {len(items)} given; at most {MAX_CONFIGS} (case, variant) configs a suite: "
                              "split it into several suites")
    if model.name is not None:
        _check_name(model.name, f"{path}: name", "it names the default results folder runs/bench-NAME")
    for name in model.variants:
        _check_name(name, f"{path}: variants", "it names the --keep-runs folder of its episodes")
    base_path = (suite_dir / model.base).resolve()
    if not base_path.is_file():
        raise ConfigError(f"{path}: base: no config file at {base_path}")
    base = load_yaml(base_path)
    common = _override_strings(model.set, suite_dir, f"{path}: set")
    variants = {name: _override_strings(ov, suite_dir, f"{path}: variants.{name}") for name, ov in model.variants.items()}
    cases: list[Case] = []
    names: list[str] = []
    for i, body in enumerate(model.cases):
        try:
            case = validate_model(CaseModel, body, f"cases[{i}]", suite_dir)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        name = case.name or case.family
        _check_name(name, f"{path}: cases[{i}].{'name' if case.name else 'family'}",
                    "it names the --keep-runs folder of the case's episodes")
        if name in names:
            raise ConfigError(f"{path}: cases[{i}].name: {name!r} repeats; give each case a unique name")
        names.append(name)
        world = {"family": case.family, **case.world}
        world_sets = [f"vehicle.world.{k}={json.dumps(_rebase(k, v, suite_dir))}" for k, v in world.items()]
        own = tuple(_override_strings(case.set, suite_dir, f"{path}: cases[{i}].set"))
        case_sets = (*common, *world_sets, *own)
        seeds = tuple(_seed_list(case.seeds if case.seeds is not None else model.seeds))
        cases.append(Case(name, case.family, case.expect, case_sets, seeds, (tuple(common), tuple(world_sets), own)))
    suite = Suite(model.name or path.stem, path, base_path, base, tuple(cases), {k: tuple(v) for k, v in variants.items()})
    suite.check_size()
    if check:
        suite.check(registry)
    return suite
