"""Describing a config (``mononav config describe``): every key's value, unit, range and description."""

from __future__ import annotations

from typing import Any, Literal, TypeGuard

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from .config_schema import PLUGIN_SECTIONS, OutputSettings, RetargetSettings, RunConfig, RunSettings

__all__ = ["describe_model", "describe_config", "format_description"]


# Units read from the key's suffix (the project's naming rule: a key ends in its unit).
_UNIT_SUFFIXES = (("_m_s2", "m/s^2"), ("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_deg_s", "deg/s"), ("_ms", "ms"),
                  ("_hz", "Hz"), ("_deg", "deg"), ("_rad", "rad"), ("_px", "px"), ("_m", "m"), ("_s", "s"),
                  ("_mb", "MB"), ("_gb", "GB"), ("_fraction", "fraction 0-1"))


def _unit_of(key: str, field_info: FieldInfo) -> str:
    extra = field_info.json_schema_extra if isinstance(field_info.json_schema_extra, dict) else {}
    if "unit" in extra:
        return str(extra["unit"])
    for suffix, unit in _UNIT_SUFFIXES:
        if key.endswith(suffix):
            return unit
    return ""


def _range_of(field_info: FieldInfo) -> str:
    """``> 0``, ``1 .. 60``, ``one of stop|clamp``: the field's constraints, in words."""
    import typing

    bounds: dict[str, Any] = {}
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
    literals: list[str] = []

    def walk(annotation: Any) -> None:
        if typing.get_origin(annotation) is Literal:
            literals.extend(str(a) for a in typing.get_args(annotation))
        for arg in typing.get_args(annotation) if typing.get_origin(annotation) is not Literal else ():
            walk(arg)

    walk(field_info.annotation)
    if literals:
        words.append("one of " + "|".join(literals))
    return ", ".join(words)


def _is_model(annotation: object) -> TypeGuard[type[BaseModel]]:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def describe_model(model: type[BaseModel], values: dict[str, Any], prefix: str) -> list[dict[str, Any]]:
    """One row per key of ``model`` (nested models flattened to dotted keys): key, value,
    unit, range and the field's description."""
    rows: list[dict[str, Any]] = []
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


def describe_config(config: RunConfig) -> list[dict[str, Any]]:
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


def format_description(rows: list[dict[str, Any]]) -> str:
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
