"""Config files as data: YAML read safely (a key given twice is an error) and ``KEY=VALUE`` overrides applied."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError

__all__ = ["parse_yaml", "load_yaml", "apply_overrides"]


# libyaml's parser when PyYAML was built with it (the wheels are): the same safe types, ~10x
# faster on a large file (a suite listing a million seeds took 92 s in the pure-Python parser).
_SAFE_LOADER: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

# A config, suite or run file is a few KiB; the largest legitimate one (a suite listing 100 000
# seeds a case, the bound suite.py enforces) is under 1 MiB. Over 4 MiB is a mistake, refused unread.
MAX_YAML_BYTES = 4 * 1024 * 1024


# No config nests past a dozen levels; deeper data would only meet recursion limits later.
MAX_YAML_DEPTH = 100


def _nested_deeper_than(data: Any, limit: int) -> bool:
    """Whether lists / mappings nest more than ``limit`` levels (walked without recursion)."""
    stack: list[tuple[Any, int]] = [(data, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > limit:
            return True
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return False


class _UniqueKeyLoader(_SAFE_LOADER):  # type: ignore[valid-type,misc]  # a class chosen at import
    """A safe loader that refuses a key given twice in one mapping (YAML says keys are unique;
    PyYAML would silently keep the last one)."""


def _construct_unique_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    seen: dict[Any, Any] = {}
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


def parse_yaml(text: str) -> Any:
    """YAML text -> Python data (safe types only; duplicate keys are errors)."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def load_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ConfigError(f"{path}: {size / 2**20:.1f} MiB, larger than any config or suite file "
                              f"(at most {MAX_YAML_BYTES // 2**20} MiB); give seeds as a count (seeds: 10) or {{start: 100, count: 10}}")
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
        if "nesting depth" in str(getattr(exc, "problem", None) or exc):  # libyaml's own bound (1000 in 0.2.5)
            raise ConfigError(f"{path}: invalid YAML (nested too deeply)") from None
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: invalid YAML ({problem})") from None
    if _nested_deeper_than(data, MAX_YAML_DEPTH):  # libyaml parses any depth; our readers recurse
        raise ConfigError(f"{path}: invalid YAML (nested too deeply), over {MAX_YAML_DEPTH} levels")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level, got {type(data).__name__}")
    return data


def apply_overrides(data: dict[str, Any], overrides: list[str], source: str = "--set") -> dict[str, Any]:
    """Apply ``a.b.c=value`` overrides (value parsed as YAML) to a nested dict copy."""
    import copy

    data = copy.deepcopy(data)
    given: dict[tuple[Any, ...], str] = {}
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
