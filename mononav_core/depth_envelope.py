"""The error envelope a depth estimator declares: how far a reading may be from the surface it
stands for, and which readings are physically possible at all.

Two consumers read it, each on its own conservative side:

- map carving (``plugins/maps``) asks for the *largest* reading a surface at depth z can give:
  a reading beyond it contradicts the surface and votes it free;
- the collision monitor asks for the *nearest* surface a reading can stand for: the body must
  keep its margin from that.

The model (all depths in metres): a surface at true z-depth g reads ``d = s * law(g)`` where
``law(g) = knee * (g / knee)^exponent`` below the near-field knee (at most ``max_factor * g``)
and ``g`` beyond it (a monocular network trained on rooms reads near floor and walls too far:
the MonoNav paper's ZoeD_N on the MAV camera), and ``log s`` spreads with a normal-equivalent
standard deviation ``log_sigma``. Each consumer chooses how many sigmas it covers (carving 3,
the monitor 4 by default). Outliers (blobs) are outside the envelope by definition: the map's
weighting and the monitor's union over several frames handle them.

``min_depth_m`` / ``max_depth_m`` is the estimator's output range: a reading outside it (with
:data:`RANGE_TOLERANCE`) is not a measurement, and the pipeline drops it (so depth of 3e38 m
everywhere reads as blind flight, not as open space).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["DepthErrorEnvelope", "UNDECLARED_ENVELOPE", "RANGE_TOLERANCE"]

# A reading this far outside the declared range (relative) is out of range; inside it, float
# rounding at the clip edges (10.000001 m from a network clipped at 10 m) stays a reading.
RANGE_TOLERANCE = 1.01


@dataclass(frozen=True)
class DepthErrorEnvelope:
    """See the module docstring. ``source`` says where the figures come from (a measurement's
    command, a paper, or "assumed")."""

    log_sigma: float
    near_knee_m: float = 0.0
    near_exponent: float = 1.0
    near_max_factor: float = 1.0
    min_depth_m: float = 0.0
    max_depth_m: float = math.inf
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("log_sigma", "near_knee_m", "min_depth_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"DepthErrorEnvelope.{name} must be a finite number >= 0, got {v!r}")
        if not (0 < self.near_exponent <= 1.0):
            raise ValueError(f"DepthErrorEnvelope.near_exponent must be in (0, 1], got {self.near_exponent!r}")
        if not (math.isfinite(self.near_max_factor) and self.near_max_factor >= 1.0):
            raise ValueError(f"DepthErrorEnvelope.near_max_factor must be a finite number >= 1, got {self.near_max_factor!r}")
        if not (self.max_depth_m > self.min_depth_m):
            raise ValueError(f"DepthErrorEnvelope: max_depth_m ({self.max_depth_m}) must exceed min_depth_m ({self.min_depth_m})")

    @property
    def has_near_law(self) -> bool:
        return self.near_knee_m > 0 and self.near_exponent < 1.0

    def scale_factor(self, sigmas: float) -> float:
        """k: the scale error covered at ``sigmas`` standard deviations (a reading within [g / k, g k])."""
        return float(math.exp(float(sigmas) * self.log_sigma))

    def largest_reading_m(self, z_m: ArrayLike, sigmas: float) -> np.ndarray:
        """The largest reading a surface at depth ``z_m`` gives within the envelope (carving's side).
        The near-field law is taken uncapped (max_factor ignored): larger, so the safe side."""
        z = np.maximum(np.asarray(z_m, dtype=np.float64), 1e-6)
        k = self.scale_factor(sigmas)
        if not self.has_near_law:
            return k * z
        near = self.near_knee_m * (z / self.near_knee_m) ** self.near_exponent
        return k * np.where(z < self.near_knee_m, np.maximum(near, z), z)

    def nearest_surface_m(self, reading_m: ArrayLike, sigmas: float, law_margin: float = 1.0) -> np.ndarray:
        """The nearest true depth a reading allows (the monitor's side): g >= max(law^-1(d / m),
        d / (m max_factor)) for the near law taken ``law_margin`` times too far, and >= d / k."""
        d = np.asarray(reading_m, dtype=np.float64)
        by_scale = d / self.scale_factor(sigmas)
        if not self.has_near_law:
            return by_scale
        q = d / float(law_margin)
        knee = self.near_knee_m
        with np.errstate(invalid="ignore"):
            inverse = np.where(q < knee, knee * (np.minimum(q, knee) / knee) ** (1.0 / self.near_exponent), q)
        return np.minimum(by_scale, np.maximum(inverse, q / self.near_max_factor))

    def in_range(self, depth_m: np.ndarray) -> np.ndarray:
        """True where a reading is inside the declared output range (NaN: False)."""
        with np.errstate(invalid="ignore"):
            return (depth_m >= self.min_depth_m / RANGE_TOLERANCE) & (depth_m <= self.max_depth_m * RANGE_TOLERANCE)

    def describe(self) -> dict[str, Any]:
        """For the run summary (JSON: an infinite range becomes null)."""
        out = asdict(self)
        if not math.isfinite(out["max_depth_m"]):
            out["max_depth_m"] = None
        return out


# What the core assumes for an estimator that declares nothing: a monocular network like ZoeD_N
# on a MAV camera (the oracle's zoedepth profile, fitted to the MonoNav paper's Table 1 with
# bench/calibrate_oracle.py: near-field knee 2.01 m, exponent 0.353, at most 3.41x too far, log
# error sigma 0.172 in all; ZoeD_N's metric bins end at 10 m). Declare your own.
UNDECLARED_ENVELOPE = DepthErrorEnvelope(
    log_sigma=0.172, near_knee_m=2.01, near_exponent=0.353, near_max_factor=3.41, min_depth_m=0.0,
    max_depth_m=math.inf, source="undeclared: the core assumes a ZoeD_N-like monocular network (docs/perception.md)")
