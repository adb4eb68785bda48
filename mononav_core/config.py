"""YAML config -> validated run description, in two phases.

Phase 1: each plugin section (``vehicle``, ``depth``, ``map``, ``planner``) names its plugin
with ``type``; the name is resolved through the registry (unknown names list the installed
ones and suggest the closest). Phase 2: the rest of the section is validated by that plugin's
own ``Params`` model, so third-party plugins get the same validation as first-party ones.
The other sections (``run``, ``retarget``, ``output``, ``seed``) have core models.

Every error is a :class:`ConfigError` with ONE line: ``FILE: dotted.key: what was expected``.

This module is the public entry point; the code lives in one module per concept:
``config_schema`` (the section models, :class:`RunConfig`), ``config_yaml`` (reading YAML,
``--set`` overrides), ``config_loading`` (two-phase validation, :func:`load_config`) and
``config_describe`` (``mononav config describe``).
"""

from __future__ import annotations

from .config_describe import describe_config, describe_model, format_description
from .config_loading import load_config, load_section, resolve_config, validate_model
from .config_schema import MAX_GOAL_M  # noqa: F401 - defined here before the split
from .config_schema import (PLUGIN_SECTIONS, TOP_LEVEL, ComponentSpec, ConfigPath, OutputSettings, RetargetSettings,
                            RunConfig, RunSettings, Strict)
from .config_yaml import apply_overrides, load_yaml, parse_yaml
from .errors import ConfigError, PluginError  # noqa: F401 - the errors it raises, importable from here

__all__ = ["PLUGIN_SECTIONS", "ConfigPath", "Strict", "RunSettings", "RetargetSettings", "OutputSettings",
           "ComponentSpec", "RunConfig", "TOP_LEVEL", "parse_yaml", "load_yaml", "apply_overrides",
           "validate_model", "resolve_config", "load_config", "load_section", "describe_config", "describe_model",
           "format_description"]

