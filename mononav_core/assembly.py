"""Assembling a run: build the components a validated config names and check they fit together.

Split from the loop (which only flies what it is given) so that ``reconstruct``, ``replay`` and
the benchmark runner build components the same way.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from .config import RunConfig
from .depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope
from .episode.recovery import recovery_problems
from .errors import ConfigError
from .interfaces import Context, DepthEstimator, MapBackend, Planner, Vehicle

__all__ = ["Components", "build_components", "check_compatibility", "declared_envelope"]


@dataclass
class Components:
    vehicle: Vehicle[Any]
    depth: DepthEstimator[Any]
    map: MapBackend[Any]
    planner: Planner[Any]
    names: dict[str, Any]
    recoveries: tuple[Any, ...] = ()  # (name, Recovery) in the configured order
    depth_envelope: DepthErrorEnvelope = UNDECLARED_ENVELOPE  # the estimator's declared error (checked)

    def close(self) -> None:
        for name, recovery in self.recoveries:
            _close_reporting(recovery, name)
        for section in ("depth", "map", "planner", "vehicle"):
            _close_reporting(getattr(self, section), self.names.get(section, section))


def _close_reporting(component: Any, name: str) -> None:
    """Close a component; a failure is reported as a warning (cleanup must go on for the rest)."""
    try:
        component.close()
    except Exception as exc:
        warnings.warn(f"closing {name!r} failed: {type(exc).__name__}: {exc}", RuntimeWarning, stacklevel=2)


def check_compatibility(specs: dict[str, Any]) -> list[str]:
    """Reasons why the selected components (classes or built instances) cannot work together."""
    provided = set(getattr(specs["vehicle"], "provides", frozenset()))
    problems = []
    for section in ("depth", "map", "planner"):
        cls = specs[section]
        missing = set(getattr(cls, "requires", frozenset())) - provided
        if missing:
            name = cls.__name__ if isinstance(cls, type) else type(cls).__name__
            problems.append(f"{section} plugin {name} requires {', '.join(sorted(missing))}, which the vehicle does not provide")
    return problems


def declared_envelope(depth: DepthEstimator[Any], name: str, source: str) -> DepthErrorEnvelope:
    """The estimator's ``error_envelope``, checked (a third party's may be anything)."""
    try:
        envelope = depth.error_envelope
    except Exception as exc:  # a plugin property: anything may come out of it
        raise ConfigError(f"{source}: depth ({name}): error_envelope failed: {type(exc).__name__}: {exc}") from None
    if not isinstance(envelope, DepthErrorEnvelope):
        raise ConfigError(f"{source}: depth ({name}): error_envelope must be a DepthErrorEnvelope, "
                          f"got {type(envelope).__name__}")
    return envelope


def build_components(config: RunConfig, output_dir: Optional[Path] = None, uses_depth: bool = True) -> Components:
    """Instantiate the four components of a validated config; config errors name the section.

    ``uses_depth=False`` (replay over a finished map) skips the depth estimator's requirements:
    it is built but never asked for depth."""
    context = Context(seed=config.seed, config_dir=config.config_dir, output_dir=output_dir)
    specs = config.components
    checked = {s: spec.cls for s, spec in specs.items()}
    if not uses_depth:
        checked["depth"] = object
    problems = check_compatibility(checked) or recovery_problems(
        [(f"recoveries[{i}]", r.name, r.cls) for i, r in enumerate(config.recoveries)], checked,
        {s: spec.name for s, spec in specs.items()})
    if problems:
        raise ConfigError(f"{config.source}: {problems[0]}")
    built = {}
    try:
        for section in ("vehicle", "depth", "map", "planner"):
            spec = specs[section]
            try:
                built[section] = spec.cls(spec.params, context)
            except (ValueError, TypeError, OSError) as exc:
                raise ConfigError(f"{config.source}: {section} ({spec.name}): {exc}") from None
            if section == "depth":
                # The map (carving) and the planner are built knowing the estimator's error.
                context = dataclasses.replace(context, depth_envelope=declared_envelope(built["depth"], spec.name,
                                                                                       config.source))
    except BaseException:
        for section, c in built.items():
            _close_reporting(c, specs[section].name)
        raise
    recoveries = []
    try:
        for i, spec in enumerate(config.recoveries):
            try:
                recoveries.append((spec.name, spec.cls(spec.params, context)))
            except (ValueError, TypeError, OSError) as exc:
                raise ConfigError(f"{config.source}: recoveries[{i}] ({spec.name}): {exc}") from None
    except BaseException:
        for section, c in built.items():
            _close_reporting(c, specs[section].name)
        for name, r in recoveries:
            _close_reporting(r, name)
        raise
    comps = Components(names={s: specs[s].name for s in specs}, recoveries=tuple(recoveries),
                       depth_envelope=context.depth_envelope or UNDECLARED_ENVELOPE, **built)
    # A built vehicle may provide less than its class (a recording without depth).
    problems = check_compatibility({"vehicle": comps.vehicle, "depth": comps.depth if uses_depth else object,
                                    "map": comps.map, "planner": comps.planner})
    problems = problems or recovery_problems(
        [(f"recoveries[{i}]", name, r) for i, (name, r) in enumerate(comps.recoveries)],
        {"vehicle": comps.vehicle, "map": comps.map, "planner": comps.planner, "depth": comps.depth}, comps.names)
    if problems:
        comps.close()
        raise ConfigError(f"{config.source}: {problems[0]}")
    if config.run.warm_start_plans > 0 and type(comps.planner).straight_plan is Planner.straight_plan:
        comps.close()
        raise ConfigError(
            f"{config.source}: run.warm_start_plans: planner {comps.names['planner']!r} has no straight plan; set 0"
        )
    need = comps.planner.required_clearance_m
    if need > comps.map.max_clearance_m + 1e-9:
        comps.close()
        raise ConfigError(
            f"{config.source}: planner asks for clearance {need} m but map.max_clearance_m is "
            f"{comps.map.max_clearance_m} m; raise map.max_clearance_m"
        )
    faults = getattr(config, "faults", None)
    if faults:
        # Injected faults (tests, drills) wrap the built plugins after every check of the real ones.
        from .faults import apply_faults

        wrapped = apply_faults({s: getattr(comps, s) for s in ("vehicle", "depth", "map", "planner")}, faults, context)
        for section, component in wrapped.items():
            setattr(comps, section, component)
    return comps
