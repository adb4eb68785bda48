"""YAML config -> validated run description, in two phases.

Phase 1: each plugin section (``vehicle``, ``depth``, ``map``, ``planner``) names its plugin
with ``type``; the name is resolved through the registry (unknown names list the installed
ones and suggest the closest). Phase 2: the rest of the section is validated by that plugin's
own ``Params`` model, so third-party plugins get the same validation as first-party ones.
The other sections (``run``, ``retarget``, ``output``, ``seed``) have core models.

Every error is a :class:`ConfigError` with ONE line: ``FILE: dotted.key: what was expected``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from .collision_monitor import CollisionMonitorSettings
from .episode.settings import EndingSettings, EstimateWatchSettings
from .errors import ConfigError, PluginError
from .plugins import SECTION_KIND, PluginRegistry, unknown_name_message

__all__ = ["PLUGIN_SECTIONS", "ConfigPath", "Strict", "RunSettings", "RetargetSettings", "OutputSettings",
           "ComponentSpec", "RunConfig", "TOP_LEVEL", "parse_yaml", "load_yaml", "apply_overrides",
           "validate_model", "resolve_config", "load_config", "load_section", "describe_config", "describe_model",
           "format_description"]

PLUGIN_SECTIONS = ("vehicle", "depth", "map", "planner")


def _resolve_config_path(value: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("config_dir")
    value = Path(value).expanduser()
    if base is not None and not value.is_absolute():
        value = (Path(base) / value).resolve()
    return value


# A path parameter: relative paths resolve against the config file's folder.
ConfigPath = Annotated[Path, AfterValidator(_resolve_config_path)]


MAX_GOAL_M = 1.0e6  # |x|, |y|, |z| of a goal: 1000 km; beyond it the arithmetic overflows (issue 24 N27)


def _finite_vector3(v):
    if v is None:
        return v
    if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
        raise ValueError("expected three finite numbers [x, y, z] in metres")
    if not all(abs(float(x)) <= MAX_GOAL_M for x in v):
        raise ValueError(f"expected three numbers [x, y, z] in metres, each within +-{MAX_GOAL_M:g} m")
    return [float(x) for x in v]


class Strict(BaseModel):
    # allow_inf_nan=False: a NaN or inf in any core float is a config error (a NaN view yaw, an
    # infinite goal tolerance that "reaches" the goal at t = 0).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _on_off(value):
    """YAML 1.1 reads the documented ``off`` / ``on`` as booleans: take them back as words."""
    if value is True:
        return "on"
    if value is False:
        return "off"
    return value


class RunSettings(Strict):
    """``run:`` section: what the navigation loop does and when it stops."""

    goal_m: Union[Annotated[list[float], AfterValidator(_finite_vector3)], Literal["vehicle"], None] = Field(
        "vehicle",
        description="Goal in the world frame [x, y, z] m; 'vehicle' takes the vehicle's default goal; null explores.",
    )
    goal_tolerance_m: float = Field(1.0, gt=0, description="Goal reached within this distance (the original used 1.0 m).")
    warm_start_plans: int = Field(
        3, ge=0, description="Straight plans flown before planning (the paper flew 3: the narrow view needs earlier frames)."
    )
    max_time_s: float = Field(120.0, gt=0, description="Time limit on the vehicle clock.")
    max_replans: Optional[int] = Field(None, ge=1, description="Stop after this many replans (timeout).")
    replan_period_s: Optional[float] = Field(
        None, gt=0, description="Replan after this long even if the plan is not finished (null: when it has been flown)."
    )
    hover_before_land_s: float = Field(0.5, ge=0, le=60)
    plan_deadline_s: Optional[float] = Field(
        None, gt=0, le=60, description="Wall-clock deadline passed to planners that take one (null: none)."
    )
    setpoint_limits: Literal["stop", "clamp"] = Field(
        "stop", description="A setpoint outside the vehicle's declared limits: 'stop' the run (error) or 'clamp' it (counted)."
    )
    blind_frames_max: Optional[int] = Field(
        8, ge=1, description="Watchdog: stop after this many frames in a row without valid depth (null: off)."
    )
    blind_valid_fraction: float = Field(
        0.02, ge=0, le=1, description="A frame is blind when its best view has less than this share of valid depth pixels."
    )
    frame_timeout_s: Optional[float] = Field(
        2.0, gt=0, description="Watchdog: stop when no camera frame arrived for this long on the vehicle clock (null: off)."
    )
    frozen_clock_steps: int = Field(20, ge=1, description="Watchdog: stop when the vehicle clock has not advanced over this many setpoints.")
    max_recoveries: int = Field(20, ge=0, description="Recoveries flown per run at most; then the next planner stop lands.")
    recovery_reset_distance_m: float = Field(
        1.0, gt=0, description="A blocked spell (recovery attempt counters) ends once planner plans have brought the vehicle "
        "this much closer to the goal (without a goal: this far from where the spell began)."
    )
    collision_monitor: CollisionMonitorSettings = Field(
        default_factory=CollisionMonitorSettings,
        description="Check every setpoint against the newest depth and the map before it is flown "
        "(mononav_core/collision_monitor.py; `off` for replay and analysis).")
    ending: EndingSettings = Field(
        default_factory=EndingSettings, description="Time limits of the landing and of signals deferred while landing "
        "and saving (mononav_core/episode/ending.py).")
    estimate_watch: EstimateWatchSettings = Field(
        default_factory=EstimateWatchSettings, description="Watchdogs for frozen odometry and pose jumps (guards.py).")
    pipelined_depth: Literal["auto", "on", "off"] = Field(
        "auto", description="Estimate depth on a worker thread, overlapping fusion, planning and flying (newest frame "
        "wins, fused with its own pose): 'auto' = on for real-time vehicles, off for simulated and playback ones."
    )

    @field_validator("pipelined_depth", mode="before")
    @classmethod
    def _pipelined_words(cls, value):
        return _on_off(value)


class RetargetSettings(Strict):
    """``retarget:`` section: how vehicle frames become the depth estimator's views."""

    camera: Union[Literal["auto"], str, dict] = Field(
        "auto", description="'auto' (the estimator's input camera), a named camera (kinect), or a camera dict."
    )
    views_yaw_deg: list[float] = Field(
        [0.0], min_length=1, description="One virtual view per yaw (deg, positive = left of the camera axis)."
    )
    views_pitch_deg: float = Field(0.0, description="Pitch of every view (deg, positive = up).")
    interpolation: Literal["linear", "nearest", "area"] = "linear"

    @field_validator("camera")
    @classmethod
    def _known_camera(cls, value):
        from .camera import camera_from_spec

        if value != "auto":
            try:
                camera_from_spec(value, "")  # the one camera-spec parser (names from plugins too)
            except ValueError as exc:
                raise ValueError(f"{exc}; or 'auto'") from None
        return value


class OutputSettings(Strict):
    """``output:`` section: the run folder."""

    dir: ConfigPath = Field(Path("runs"), description="Parent folder of run folders (relative to the config file).")
    record_frames: bool = Field(True, description="Write frames and poses in the MonoNav dataset layout.")
    record_views: bool = Field(False, description="Also write retargeted views and depth (kinect-* folders).")
    save_map: bool = True
    plot: bool = True
    progress: Literal["auto", "on", "off"] = "auto"
    keep: Literal["everything", "summary+map", "summary"] = Field(
        "everything", description="What the run folder keeps at the end: everything; summary+map (summary.json, "
        "config.yaml, the map files); summary (summary.json and config.yaml). See docs/outputs.md.")

    @field_validator("progress", mode="before")
    @classmethod
    def _progress_words(cls, value):
        return _on_off(value)


@dataclass(frozen=True)
class ComponentSpec:
    section: str
    kind: str
    name: str
    cls: type
    params: BaseModel

    def dump(self) -> dict:
        return {"type": self.name, **self.params.model_dump(mode="json")}


@dataclass(frozen=True)
class RunConfig:
    """A validated config: plugin specs plus the core sections."""

    source: str
    config_dir: Path
    seed: int
    components: dict[str, ComponentSpec]
    run: RunSettings
    retarget: RetargetSettings
    output: OutputSettings
    raw: dict = field(default_factory=dict)
    recoveries: tuple[ComponentSpec, ...] = ()
    faults: tuple = ()  # mononav_core.faults.FaultSpec entries (fault injection; empty normally)
    viewer: Optional[ComponentSpec] = None

    def dump(self) -> dict:
        """The fully resolved config (defaults filled in), ready for YAML."""
        out: dict[str, Any] = {"seed": self.seed}
        for section in PLUGIN_SECTIONS:
            out[section] = self.components[section].dump()
        out["recoveries"] = [spec.dump() for spec in self.recoveries]
        if self.faults:
            out["faults"] = [f.model_dump(mode="json") for f in self.faults]
        out["viewer"] = self.viewer.dump() if self.viewer is not None else None
        out["retarget"] = self.retarget.model_dump(mode="json")
        out["run"] = self.run.model_dump(mode="json")
        out["output"] = self.output.model_dump(mode="json")
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.dump(), sort_keys=False)


TOP_LEVEL = {"seed", "run", "retarget", "output", "recoveries", "viewer", "faults", *PLUGIN_SECTIONS}


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (YAML says keys are unique;
    PyYAML would silently keep the last one)."""


def _construct_unique_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue  # the base constructor reports unhashable keys
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def parse_yaml(text: str):
    """YAML text -> Python data (safe types only; duplicate keys are errors)."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def load_yaml(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") from None
    try:
        data = parse_yaml(text)
    except RecursionError:
        raise ConfigError(f"{path}: invalid YAML (nested too deeply)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: invalid YAML ({problem})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level, got {type(data).__name__}")
    return data


def apply_overrides(data: dict, overrides: list[str], source: str = "--set") -> dict:
    """Apply ``a.b.c=value`` overrides (value parsed as YAML) to a nested dict copy."""
    import copy

    data = copy.deepcopy(data)
    given: dict[tuple, str] = {}
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"{source} {item!r}: expected KEY=VALUE, e.g. planner.min_clearance_m=0.3")
        key, _, text = item.partition("=")
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise ConfigError(f"{source} {item!r}: empty key")
        # A key given twice, or a section set after one of its keys (which it would silently
        # replace), is a mistake: the last one would win without a word (issue 24 N18).
        for earlier_parts, earlier in given.items():
            if tuple(parts) == earlier_parts:
                raise ConfigError(f"{source} {'.'.join(parts)}: given twice ({earlier!r} and {item!r}); give each key once")
            if tuple(parts) == earlier_parts[:len(parts)]:
                raise ConfigError(f"{source} {item!r}: replaces the whole of {'.'.join(parts)}, dropping the earlier "
                                  f"{earlier!r}; put the section first or merge them into one value")
        given[tuple(parts)] = item
        try:
            value = parse_yaml(text)  # duplicate keys inside the value are refused too
        except yaml.constructor.ConstructorError as exc:
            if "duplicate key" in str(exc):
                raise ConfigError(f"{source} {item!r}: {exc.problem}") from None
            value = text
        except yaml.YAMLError:
            value = text
        node = data
        for p in parts[:-1]:
            if node.get(p) is None:
                node[p] = {}
            if not isinstance(node[p], dict):
                raise ConfigError(f"{source} {item!r}: {p!r} is not a section")
            node = node[p]
        node[parts[-1]] = value
    return data


def _suggest(word: str, options) -> str:
    from .suggest import did_you_mean

    return did_you_mean(word, options)


def _describe_error(err: dict, model: type[BaseModel]) -> tuple[str, str]:
    """(dotted location inside the model, what was expected) for one pydantic error."""
    loc = [str(p) for p in err.get("loc", ())]
    etype = err.get("type", "")
    if etype == "extra_forbidden":
        # Suggest among the fields of the (possibly nested) model at that location.
        fields = _fields_at(model, loc[:-1])
        expected = f"unknown key{_suggest(loc[-1], fields)} (allowed: {', '.join(sorted(fields))})"
        return ".".join(loc), expected
    msg = err.get("msg", "invalid value").removeprefix("Value error, ")
    # Unions produce one error per branch; drop the branch tags from the location.
    loc = [p for p in loc if not (p.startswith("list[") or p.startswith("literal[") or p in ("function-after[_finite_vector3(), list[float]]",))]
    if "input" in err and etype not in ("missing",):
        shown = repr(err["input"])
        if len(shown) > 60:
            shown = shown[:57] + "..."
        msg = f"{msg}, got {shown}"
    return ".".join(loc), msg


def _fields_at(model: type[BaseModel], loc: list[str]) -> list[str]:
    current = model
    for part in loc:
        f = getattr(current, "model_fields", {}).get(part)
        ann = getattr(f, "annotation", None)
        if ann is None or not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            return list(getattr(current, "model_fields", {}))
        current = ann
    return list(getattr(current, "model_fields", {}))


def validate_model(model: type[BaseModel], data: dict, where: str, config_dir: Path) -> BaseModel:
    """Validate ``data`` against ``model``; raise a one-line ConfigError at ``where``."""
    try:
        return model.model_validate(data, context={"config_dir": config_dir})
    except ValidationError as exc:
        described = [_describe_error(e, model) for e in exc.errors()]
        key, expected = described[0]
        # A union reports one error per branch at the same key: count other keys only.
        others = len({k for k, _ in described if k != key})
        dotted = f"{where}.{key}" if key else where
        more = f" (and {others} more error{'s' if others > 1 else ''})" if others else ""
        raise ConfigError(f"{dotted}: {expected}{more}") from None


def resolve_config(
    data: dict,
    registry: PluginRegistry,
    source: str = "<config>",
    config_dir: Optional[Path] = None,
) -> RunConfig:
    """Two-phase validation of a config dict. Errors are prefixed with ``source``."""
    config_dir = Path(config_dir) if config_dir is not None else Path.cwd()
    try:
        for key in data:
            if key not in TOP_LEVEL:
                raise ConfigError(f"{key}: unknown section{_suggest(key, TOP_LEVEL)} (allowed: {', '.join(sorted(TOP_LEVEL))})")
        seed = data.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")
        components = {}
        for section in PLUGIN_SECTIONS:
            components[section] = _resolve_component(section, data.get(section), registry, config_dir)
        recoveries = _resolve_recoveries(data.get("recoveries"), registry, config_dir)
        viewer = (None if data.get("viewer") in (None, False)
                  else _resolve_component("viewer", data.get("viewer"), registry, config_dir, kind="viewers"))
        run = validate_model(RunSettings, data.get("run") or {}, "run", config_dir)
        retarget = validate_model(RetargetSettings, data.get("retarget") or {}, "retarget", config_dir)
        output = validate_model(OutputSettings, data.get("output") or {}, "output", config_dir)
        faults = _resolve_faults(data.get("faults"), config_dir)
        _check_fault_methods(faults, components)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return RunConfig(source, config_dir, seed, components, run, retarget, output, raw=data, recoveries=recoveries,
                     viewer=viewer, faults=faults)


def _resolve_faults(body, config_dir: Path) -> tuple:
    """``faults:``: a list of ``{target, kind, at_frame, ...}`` entries (see mononav_core.faults)."""
    from .faults import FaultSpec

    if body is None:
        return ()
    if not isinstance(body, list):
        raise ConfigError(f"faults: expected a list of {{target: depth|map|planner|vehicle, kind: ..., at_frame: N}}, "
                          f"got {type(body).__name__}")
    return tuple(validate_model(FaultSpec, item if isinstance(item, dict) else {"kind": item}, f"faults[{i}]", config_dir)
                 for i, item in enumerate(body))


def _check_fault_methods(faults, components: dict) -> None:
    """Every ``faults:`` entry acts on a method its target plugin has (issue 24 N23): found at
    ``config check``, not as an error mid-flight."""
    section_of = {"depth": "depth", "map": "map", "planner": "planner", "vehicle": "vehicle"}
    for i, fault in enumerate(faults):
        spec = components.get(section_of.get(fault.target, fault.target))
        if spec is None:
            continue
        method = fault.call
        if not callable(getattr(spec.cls, method, None)):
            public = sorted(n for n in dir(spec.cls) if not n.startswith("_") and callable(getattr(spec.cls, n, None))
                            and not isinstance(getattr(spec.cls, n, None), type))
            raise ConfigError(f"faults[{i}].method: the {fault.target} plugin {spec.name!r} has no method {method!r}"
                              f"{_suggest(method, public)} (methods: {', '.join(public)})")


def _resolve_recoveries(body, registry: PluginRegistry, config_dir: Path) -> tuple[ComponentSpec, ...]:
    """``recoveries:``: an ordered list of ``{type: NAME, ...}`` (or bare names); absent or [] = none."""
    if body is None:
        return ()
    if not isinstance(body, list):
        raise ConfigError(f"recoveries: expected a list of {{type: NAME, ...}}, got {type(body).__name__}")
    return tuple(_resolve_component(f"recoveries[{i}]", item, registry, config_dir, kind="recoveries")
                 for i, item in enumerate(body))


def _resolve_component(section: str, body, registry: PluginRegistry, config_dir: Path,
                       kind: Optional[str] = None) -> ComponentSpec:
    kind = kind or SECTION_KIND[section]
    if body is None:
        raise ConfigError(f"{section}: missing section; expected {{type: NAME, ...}} with NAME one of {registry.names(kind)}")
    if isinstance(body, str):
        body = {"type": body}
    if not isinstance(body, dict):
        raise ConfigError(f"{section}: expected a mapping with a 'type' key, got {type(body).__name__}")
    body = dict(body)
    name = body.pop("type", None)
    if name is None:
        raise ConfigError(f"{section}.type: missing; expected one of {registry.names(kind)}")
    if str(name) not in registry.names(kind) and str(name) not in registry.names(kind, include_disabled=True):
        raise ConfigError(f"{section}.type: {unknown_name_message(kind, name, registry.names(kind))}")
    try:  # a disabled plugin is refused by load() with a line that says it is disabled
        cls = registry.load(kind, str(name))
    except PluginError as exc:
        raise ConfigError(f"{section}.type: {exc}") from None
    params = validate_model(cls.Params, body, section, config_dir)
    bad = _non_finite(params)
    if bad is not None:
        key, value = bad
        raise ConfigError(f"{section}.{key}: expected a finite number, got {value!r} "
                          f"(infinity and NaN are refused in plugin parameters; use null where the key allows none)")
    return ComponentSpec(section, kind, str(name), cls, params)


def _non_finite(value, path: str = ""):
    """(dotted key, value) of the first non-finite float the user set in ``value`` (a params
    model, list or dict), else None. Only keys given explicitly are checked: a plugin may use
    an infinite default internally; a user's ``.inf`` (which pydantic accepts unless a model
    says allow_inf_nan=False) silently disables whatever limit it sets."""
    if isinstance(value, float):
        return (path, value) if not math.isfinite(value) else None
    if isinstance(value, BaseModel):
        for name in sorted(value.model_fields_set):
            found = _non_finite(getattr(value, name, None), f"{path}.{name}" if path else name)
            if found is not None:
                return found
        return None
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            found = _non_finite(item, f"{path}[{i}]")
            if found is not None:
                return found
        return None
    if isinstance(value, dict):
        for k, item in value.items():
            found = _non_finite(item, f"{path}.{k}" if path else str(k))
            if found is not None:
                return found
    return None


def load_config(path, registry: PluginRegistry, overrides: Optional[list[str]] = None) -> RunConfig:
    """Read, override and validate a YAML config file."""
    path = Path(path)
    data = load_yaml(path)
    try:
        data = apply_overrides(data, overrides or [])
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return resolve_config(data, registry, source=str(path), config_dir=path.resolve().parent)


def load_section(path, section: str, registry: PluginRegistry, overrides: Optional[list[str]] = None) -> ComponentSpec:
    """One component section of a YAML config file (``"planner"``, ``"map"``, ...), read,
    overridden and validated exactly as :func:`load_config` would, without resolving the rest:
    for tools that need one component (e.g. ``mononav primitives`` draws the planner's library)."""
    if section not in PLUGIN_SECTIONS:
        raise ConfigError(f"load_section: unknown section {section!r}{_suggest(section, PLUGIN_SECTIONS)} "
                          f"(component sections: {', '.join(PLUGIN_SECTIONS)})")
    path = Path(path)
    data = load_yaml(path)
    try:
        data = apply_overrides(data, overrides or [])
        return _resolve_component(section, data.get(section), registry, path.resolve().parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


# -- describing a config (``mononav config describe`` / ``config show --describe``) --------------

# Units read from the key's suffix (the project's naming rule: a key ends in its unit).
_UNIT_SUFFIXES = (("_m_s2", "m/s^2"), ("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_deg_s", "deg/s"), ("_ms", "ms"),
                  ("_hz", "Hz"), ("_deg", "deg"), ("_rad", "rad"), ("_px", "px"), ("_m", "m"), ("_s", "s"),
                  ("_mb", "MB"), ("_gb", "GB"), ("_fraction", "fraction 0-1"))


def _unit_of(key: str, field_info) -> str:
    extra = field_info.json_schema_extra if isinstance(field_info.json_schema_extra, dict) else {}
    if "unit" in extra:
        return str(extra["unit"])
    for suffix, unit in _UNIT_SUFFIXES:
        if key.endswith(suffix):
            return unit
    return ""


def _range_of(field_info) -> str:
    """``> 0``, ``1 .. 60``, ``one of stop|clamp``: the field's constraints, in words."""
    import typing

    bounds = {}
    for meta in field_info.metadata:
        for name in ("gt", "ge", "lt", "le", "min_length", "max_length"):
            value = getattr(meta, name, None)
            if value is not None:
                bounds[name] = value
    lo = f"> {bounds['gt']}" if "gt" in bounds else (f">= {bounds['ge']}" if "ge" in bounds else "")
    hi = f"< {bounds['lt']}" if "lt" in bounds else (f"<= {bounds['le']}" if "le" in bounds else "")
    words = [w for w in (lo, hi) if w]
    if "min_length" in bounds:
        words.append(f"at least {bounds['min_length']} item(s)")
    literals = []

    def walk(annotation):
        if typing.get_origin(annotation) is Literal:
            literals.extend(str(a) for a in typing.get_args(annotation))
        for arg in typing.get_args(annotation) if typing.get_origin(annotation) is not Literal else ():
            walk(arg)

    walk(field_info.annotation)
    if literals:
        words.append("one of " + "|".join(literals))
    return ", ".join(words)


def _is_model(annotation) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def describe_model(model: type[BaseModel], values: dict, prefix: str) -> list[dict]:
    """One row per key of ``model`` (nested models flattened to dotted keys): key, value,
    unit, range and the field's description."""
    rows = []
    for key, info in model.model_fields.items():
        dotted = f"{prefix}.{key}" if prefix else key
        value = values.get(key) if isinstance(values, dict) else None
        if _is_model(info.annotation):
            doc = (info.annotation.__doc__ or "").strip().splitlines()
            rows.append({"key": dotted, "value": None, "unit": "", "range": "", "section": True,
                         "description": (info.description or (doc[0] if doc else "")).strip()})
            rows.extend(describe_model(info.annotation, value if isinstance(value, dict) else {}, dotted))
            continue
        rows.append({"key": dotted, "value": value, "unit": _unit_of(key, info), "range": _range_of(info),
                     "description": (info.description or "").strip()})
    return rows


def describe_config(config: RunConfig) -> list[dict]:
    """Every key of a resolved config with its value, unit, range and description (from the
    pydantic fields of the core sections and of each selected plugin's ``Params``)."""
    dumped = config.dump()
    rows = [{"key": "seed", "value": config.seed, "unit": "", "range": ">= 0",
             "description": "Seed of every random draw of the run (simulator, planners, noise)."}]
    specs = [(s, config.components[s]) for s in PLUGIN_SECTIONS]
    specs += [(f"recoveries[{i}]", spec) for i, spec in enumerate(config.recoveries)]
    if config.viewer is not None:
        specs.append(("viewer", config.viewer))
    for section, spec in specs:
        doc = (spec.cls.__doc__ or "").strip().splitlines()
        rows.append({"key": f"{section}.type", "value": spec.name, "unit": "", "range": "",
                     "description": f"{spec.kind} plugin" + (f": {doc[0]}" if doc else "")})
        rows.extend(describe_model(type(spec.params), spec.params.model_dump(mode="json"), section))
    for section, model in (("retarget", RetargetSettings), ("run", RunSettings), ("output", OutputSettings)):
        rows.extend(describe_model(model, dumped[section], section))
    return rows


def format_description(rows: list[dict]) -> str:
    """The rows as text: ``key = value  [unit; range]`` then the description, indented."""
    import json as _json

    lines = []
    for row in rows:
        if row.get("section"):
            lines.append(f"{row['key']}:  {row['description']}".rstrip())
            continue
        value = _json.dumps(row["value"]) if not isinstance(row["value"], str) else row["value"]
        meta = "; ".join(x for x in (row["unit"], row["range"]) if x)
        lines.append(f"{row['key']} = {value}" + (f"  [{meta}]" if meta else ""))
        if row["description"]:
            lines.append(f"    {row['description']}")
    return "\n".join(lines) + "\n"
