"""Fault injection for any plugin: the config's top-level ``faults:`` section.

    faults:
      - {target: depth, kind: nan_depth, at_frame: 5}          # from frame 5 on
      - {target: planner, kind: raise, at_frame: 3, frames: 1}
      - {target: map, kind: slow, factor: 4}
      - {target: vehicle, kind: hang, method: apply, duration_s: 30}

``apply_faults(components, faults)`` returns the components with the targeted ones wrapped. A
wrapped component is an instance of a subclass of the component's own class that shares the
original's attribute dictionary, so everything else (``provides``, ``requires``, ``camera``,
``params``, properties, plain attributes, ``isinstance``) is the original's; only the targeted
method misbehaves, for the frames the entry names.

Frames: ``at_frame`` / ``frames`` count camera frames. Depth faults read the frame from the view
(``View.frame_index``); the other targets use the index of the newest frame the vehicle has
delivered (0 before the first), which the wrapper reads from ``vehicle.observe()`` results
(the caller may pass ``frame_index``, a callable, instead). Kinds (and the targets they fit):

- ``raise`` (any): raise ``exception`` (RuntimeError, OSError, MemoryError, SystemExit,
  KeyboardInterrupt) naming the fault.
- ``hang`` (any): sleep ``duration_s`` (default an hour) before the call: a plugin that never
  answers (signals still work).
- ``slow`` (any): make the call ``factor`` times as long (sleep after it).
- ``nan_depth`` / ``inf_depth`` / ``negative_depth`` (depth): every pixel NaN / +inf / -1 m.
- ``invalid_depth`` (depth): no pixel valid, a mix of NaN, +inf, 0 and negative values.
- ``wrong_shape`` (depth): a valid image at half the view's size.
- ``nan_setpoint`` (planner): the plan's first setpoint has a NaN forward velocity.
- ``zero_duration_setpoint`` (planner): every setpoint of the plan lasts 0 s.
"""

from __future__ import annotations

import builtins
import dataclasses
import functools
import time
from typing import Any, Callable, Literal, Optional, Sequence, TypeVar, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = ["FAULT_TARGETS", "DEFAULT_METHOD", "ANY_TARGET_KINDS", "DEPTH_KINDS", "PLAN_KINDS", "FAULT_KINDS",
           "EXCEPTIONS", "InjectedFault", "FaultSpec", "parse_faults", "apply_faults", "unwrap"]

FaultTarget = Literal["depth", "map", "planner", "vehicle"]
FAULT_TARGETS: tuple[str, ...] = get_args(FaultTarget)
# The call each target's faults act on unless ``method`` names another.
DEFAULT_METHOD = {"depth": "estimate", "map": "integrate", "planner": "plan", "vehicle": "observe"}
_AnyTargetKind = Literal["raise", "hang", "slow"]
_DepthKind = Literal["nan_depth", "inf_depth", "negative_depth", "invalid_depth", "wrong_shape"]
_PlanKind = Literal["nan_setpoint", "zero_duration_setpoint"]
FaultKind = Literal[_AnyTargetKind, _DepthKind, _PlanKind]
ExceptionName = Literal["RuntimeError", "OSError", "MemoryError", "SystemExit", "KeyboardInterrupt"]
ANY_TARGET_KINDS: tuple[str, ...] = get_args(_AnyTargetKind)
DEPTH_KINDS: tuple[str, ...] = get_args(_DepthKind)
PLAN_KINDS: tuple[str, ...] = get_args(_PlanKind)
FAULT_KINDS = ANY_TARGET_KINDS + DEPTH_KINDS + PLAN_KINDS
EXCEPTIONS: tuple[str, ...] = get_args(ExceptionName)

_C = TypeVar("_C")


class InjectedFault(RuntimeError):
    """The default exception of a ``raise`` fault."""


class FaultSpec(BaseModel):
    """One ``faults:`` entry."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    target: FaultTarget
    kind: FaultKind
    at_frame: int = Field(0, ge=0, description="First frame the fault acts on.")
    frames: Optional[int] = Field(None, ge=1, description="How many frames it lasts (null: to the end).")
    method: Optional[str] = Field(None, description="The call it acts on (default: estimate / integrate / plan / observe).")
    exception: ExceptionName = Field("RuntimeError", description="raise: what is raised.")
    duration_s: float = Field(3600.0, gt=0, le=86400, description="hang: how long the call blocks.")
    factor: float = Field(5.0, ge=1, le=1000, description="slow: the call takes this many times as long.")

    @model_validator(mode="after")
    def _fits_target(self) -> FaultSpec:
        if self.kind in DEPTH_KINDS and self.target != "depth":
            raise ValueError(f"kind {self.kind} returns a depth image: target must be depth, got {self.target}")
        if self.kind in PLAN_KINDS and self.target != "planner":
            raise ValueError(f"kind {self.kind} changes a plan: target must be planner, got {self.target}")
        method = self.call
        if self.kind in DEPTH_KINDS and method != "estimate":
            raise ValueError(f"kind {self.kind} acts on estimate, not {method}")
        if self.kind in PLAN_KINDS and method not in ("plan", "straight_plan"):
            raise ValueError(f"kind {self.kind} acts on plan or straight_plan, not {method}")
        if method.startswith("_") or not method.isidentifier():
            raise ValueError(f"method {method!r}: expected the name of a public method of the {self.target} plugin")
        return self

    @property
    def call(self) -> str:
        return self.method or DEFAULT_METHOD[self.target]

    def active(self, frame: int) -> bool:
        return frame >= self.at_frame and (self.frames is None or frame < self.at_frame + self.frames)

    def describe(self, frame: int) -> str:
        return f"injected fault {self.kind} ({self.target}.{self.call}) at frame {frame}"


def parse_faults(body: object) -> tuple[FaultSpec, ...]:
    """The ``faults:`` section (a list of entries; absent or [] = none) as validated specs.
    Raises ValueError / pydantic ValidationError; config.py turns them into one-line errors."""
    if body is None:
        return ()
    if not isinstance(body, list):
        raise ValueError(f"expected a list of {{target: ..., kind: ..., at_frame: N}}, got {type(body).__name__}")
    return tuple(FaultSpec.model_validate(item) for item in body)


class _NewestFrame:
    """The index of the newest frame ``vehicle.observe()`` delivered (the frame the loop is on)."""

    def __init__(self) -> None:
        self.index = 0

    def __call__(self) -> int:
        return self.index

    def seen(self, observation: object) -> None:
        frame = getattr(observation, "frame", None)
        if frame is not None:
            self.index = int(frame.index)


def apply_faults(components: dict[str, Any], faults: Sequence[FaultSpec], context: object = None, *,
                 frame_index: Optional[Callable[[], int]] = None) -> dict[str, Any]:
    """``components`` (section -> component) with every component a fault targets wrapped.

    Components no fault targets are returned as they are (the vehicle is also wrapped, without
    faults of its own, to follow the frame index when faults of other targets need it); the input
    dict is not changed. A fault whose ``method`` the component lacks is a ValueError naming it.
    ``context`` (the run's Context) is accepted for the assembly's call; the faults draw nothing
    random."""
    faults = tuple(faults)
    out = dict(components)
    tracker: Optional[_NewestFrame] = None
    if frame_index is None and "vehicle" in out and any(f.target != "depth" for f in faults):
        tracker = _NewestFrame()
        frame_index = tracker
    for target in FAULT_TARGETS:
        mine = [f for f in faults if f.target == target]
        if target not in out or not (mine or (target == "vehicle" and tracker is not None)):
            continue
        out[target] = _wrap(out[target], mine, frame_index, tracker if target == "vehicle" else None)
    return out


def unwrap(component: _C) -> _C:
    """The original of a wrapped component (itself when not wrapped)."""
    original: _C = getattr(component, "_faults_original", component)
    return original


def _wrap(component: _C, faults: list[FaultSpec], frame_index: Optional[Callable[[], int]],
          tracker: Optional[_NewestFrame] = None) -> _C:
    base = type(unwrap(component))
    for f in faults:
        if not callable(getattr(base, f.call, None)):
            raise ValueError(f"faults: {f.target} plugin {base.__name__} has no method {f.call!r}")
    counters: dict[str, int] = {}
    methods: dict[str, Callable[..., Any]] = {}
    names = {f.call for f in faults} | ({"observe"} if tracker is not None else set())
    for name in sorted(names):
        methods[name] = _faulty_method(getattr(base, name), name, [f for f in faults if f.call == name],
                                       frame_index, counters, tracker if name == "observe" else None)
    cls = type(f"Faulty{base.__name__}", (base,), {**methods, "__module__": base.__module__,
                                                    "__qualname__": f"Faulty{base.__qualname__}"})
    wrapped: _C = object.__new__(cls)
    original = unwrap(component)
    # Share the original's state: attributes read or written through either are the same.
    object.__setattr__(wrapped, "__dict__", original.__dict__)
    setattr(cls, "_faults_original", original)
    setattr(cls, "_faults", tuple(faults))
    return wrapped


def _faulty_method(method: Callable[..., Any], name: str, faults: list[FaultSpec], frame_index: Optional[Callable[[], int]],
                   counters: dict[str, Any], tracker: Optional[_NewestFrame] = None) -> Callable[..., Any]:
    @functools.wraps(method)
    def call(self: object, *args: Any, **kwargs: Any) -> Any:
        frame = _frame_of(args, kwargs, frame_index, counters, name) if faults else 0
        active = [f for f in faults if f.active(frame)]
        for f in active:
            if f.kind == "raise":
                raise _exception(f, frame)
            if f.kind == "hang":
                time.sleep(f.duration_s)
        t0 = time.perf_counter()
        result = method(self, *args, **kwargs)
        elapsed = time.perf_counter() - t0
        if tracker is not None:
            tracker.seen(result)
        for f in active:
            if f.kind == "slow":
                time.sleep((f.factor - 1.0) * elapsed)
            elif f.kind in DEPTH_KINDS:
                result = _bad_depth(result, f.kind)
            elif f.kind in PLAN_KINDS:
                result = _bad_plan(result, f.kind)
        return result

    return call


def _frame_of(args: tuple[Any, ...], kwargs: dict[str, Any], frame_index: Optional[Callable[[], int]],
              counters: dict[str, int], name: str) -> int:
    view = kwargs.get("view", args[0] if args else None)
    if name == "estimate" and hasattr(view, "frame_index"):
        return int(getattr(view, "frame_index"))
    if frame_index is not None:
        return int(frame_index())
    n = counters.get(name, 0)
    counters[name] = n + 1
    return n


def _exception(f: FaultSpec, frame: int) -> BaseException:
    message = f.describe(frame)
    if f.exception == "RuntimeError":
        return InjectedFault(message)
    if f.exception == "SystemExit":
        return SystemExit(3)  # what a plugin calling sys.exit(3) raises
    exc: BaseException = getattr(builtins, f.exception)(message)
    return exc


def _bad_depth(depth: object, kind: str) -> object:
    from .types import DepthImage

    if not isinstance(depth, DepthImage):
        return depth  # the plugin itself returned something wrong: leave it for the loop's check
    shape = depth.depth_m.shape
    if kind == "wrong_shape":
        h, w = max(1, shape[0] // 2), max(1, shape[1] // 2)
        camera = depth.camera.scaled(w, h)
        return DepthImage(np.full((h, w), 2.0, np.float32), camera)
    if kind == "nan_depth":
        values = np.full(shape, np.nan, np.float32)
    elif kind == "inf_depth":
        values = np.full(shape, np.inf, np.float32)
    elif kind == "negative_depth":
        values = np.full(shape, -1.0, np.float32)
    else:  # invalid_depth: every way a pixel can be invalid, tiled
        pattern = np.array([np.nan, np.inf, 0.0, -1.0, -np.inf], np.float32)
        values = pattern[np.arange(shape[0] * shape[1]) % len(pattern)].reshape(shape)
    return DepthImage(values, depth.camera)


def _bad_plan(result: object, kind: str) -> object:
    from .types import Plan

    if not isinstance(result, Plan) or not result.setpoints:
        return result  # a Stop (or nothing to corrupt)
    setpoints = list(result.setpoints)
    if kind == "nan_setpoint":
        setpoints[0] = dataclasses.replace(setpoints[0], vx_m_s=float("nan"))
    else:
        setpoints = [dataclasses.replace(s, duration_s=0.0) for s in setpoints]
    return dataclasses.replace(result, setpoints=tuple(setpoints))
