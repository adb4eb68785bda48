"""Loading a config: two-phase validation (plugin name, then its Params) into a RunConfig, one-line errors."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, TypeVar

from pydantic import BaseModel, ValidationError

from .config_schema import (PLUGIN_SECTIONS, TOP_LEVEL, ComponentSpec, OutputSettings, RetargetSettings, RunConfig,
                            RunSettings)
from .config_yaml import apply_overrides, load_yaml
from .errors import ConfigError, PluginError
from .plugins import SECTION_KIND, PluginRegistry, unknown_name_message

__all__ = ["validate_model", "resolve_config", "load_config", "load_section"]

_M = TypeVar("_M", bound=BaseModel)


def _suggest(word: str, options: Iterable[str]) -> str:
    from .suggest import did_you_mean

    return did_you_mean(word, options)


def _describe_error(err: Mapping[str, Any], model: type[BaseModel]) -> tuple[str, str]:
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


def validate_model(model: type[_M], data: dict[str, Any], where: str, config_dir: Path) -> _M:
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
    data: dict[str, Any],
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


def _resolve_faults(body: object, config_dir: Path) -> tuple[Any, ...]:
    """``faults:``: a list of ``{target, kind, at_frame, ...}`` entries (see mononav_core.faults)."""
    from .faults import FaultSpec

    if body is None:
        return ()
    if not isinstance(body, list):
        raise ConfigError(f"faults: expected a list of {{target: depth|map|planner|vehicle, kind: ..., at_frame: N}}, "
                          f"got {type(body).__name__}")
    return tuple(validate_model(FaultSpec, item if isinstance(item, dict) else {"kind": item}, f"faults[{i}]", config_dir)
                 for i, item in enumerate(body))


def _check_fault_methods(faults: Iterable[Any], components: dict[str, Any]) -> None:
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


def _resolve_recoveries(body: object, registry: PluginRegistry, config_dir: Path) -> tuple[ComponentSpec, ...]:
    """``recoveries:``: an ordered list of ``{type: NAME, ...}`` (or bare names); absent or [] = none."""
    if body is None:
        return ()
    if not isinstance(body, list):
        raise ConfigError(f"recoveries: expected a list of {{type: NAME, ...}}, got {type(body).__name__}")
    return tuple(_resolve_component(f"recoveries[{i}]", item, registry, config_dir, kind="recoveries")
                 for i, item in enumerate(body))


def _resolve_component(section: str, body: object, registry: PluginRegistry, config_dir: Path,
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


def _non_finite(value: object, path: str = "") -> Optional[tuple[str, Any]]:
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


def load_config(path: str | os.PathLike[str], registry: PluginRegistry, overrides: Optional[list[str]] = None) -> RunConfig:
    """Read, override and validate a YAML config file."""
    path = Path(path)
    data = load_yaml(path)
    try:
        data = apply_overrides(data, overrides or [])
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return resolve_config(data, registry, source=str(path), config_dir=path.resolve().parent)


def load_section(path: str | os.PathLike[str], section: str, registry: PluginRegistry, overrides: Optional[list[str]] = None) -> ComponentSpec:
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
