"""``oracle``: ground-truth depth, exact or with a ZoeDepth-like error model.

It needs ``ground_truth`` (only the simulator, or a dataset with depth, provides it): the
pipeline fills ``view.ground_truth_depth_m`` with exact z-depth in the view camera.

Noise profile ``zoedepth`` works in log depth, per view, seeded from the run seed, the frame
index and the view index (the same view always gets the same error)::

    g' = sqrt(g^2 + f^2)                           soft floor (off in the zoedepth profile)
    log d = log d_ref + b (log g' - log d_ref)     range compression (b = 1: off)
          + min(log m, (1 - c) max(0, log k - log g'))
                                                   near field too far: nearer than the knee k,
                                                   d = k (g' / k)^c, at most m times too far
                                                   (ZoeD_N over-estimates the close floor and
                                                   walls of undistorted fish-eye views)
          - (1 - c_f) max(0, log g' - log k_f)     far field too near: beyond the knee k_f,
                                                   d = k_f (g' / k_f)^c_f (assumed: a network
                                                   trained on NYU's rooms pulls a long hallway's
                                                   far end in)
          + s                                      per-frame scale error, s ~ N(mu_s, sigma_s)
          + D(u, v)                                smooth low-frequency distortion (a coarse
                                                   random grid, bicubically upsampled)
          + n(u, v)                                per-pixel noise, n ~ N(0, sigma_n)
          + sum_k a_k w_k(u, v)                    outlier blobs: Poisson count, soft discs
                                                   centred on near surfaces, log factors
                                                   a_k ~ N(mu_a, sigma_a); a blob stays on the near
                                                   surface it hit (fades out on pixels farther
                                                   than gate x its centre's depth)

then clipped to the model's output range (ZoeD_N's metric bins span 0.001-10 m: transformers'
ZoeDepthConfig bin_configurations). With ``correlation_frames`` > 0, s and D follow an AR(1)
process over frames instead of being drawn anew: a network's error is a function of the image,
and consecutive frames are nearly the same image, so the error persists and fusion cannot
average it away. The constants below were fitted (bench/calibrate_oracle.py --sim --fit) on
views of closed-loop simulated flights (straight hallway, T-intersection, curved hallway) so that
the metrics against ground truth, pooled over those worlds and scored as ``mononav eval-depth``
does (ground truth up to 10 m), land near the MonoNav paper's Table 1 for ZoeDepth on the MAV
camera (delta1 0.62, delta2 0.85, delta3 0.95, REL 0.48, RMSE 1.05 m, log10 0.11, PCD 0.41 m);
docs/perception.md gives the figures and the tests state the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Annotated, Literal, Optional, Sequence

import cv2
import numpy as np
from pydantic import AfterValidator, Field


from mononav_core.camera import PinholeCamera
from mononav_core.depth_envelope import DepthErrorEnvelope
from mononav_core.errors import InputError
from mononav_core.interfaces import GROUND_TRUTH, Context, DepthEstimator, Params
from mononav_core.types import DepthImage, View

from .common import CameraSpec, check_view_image, resolve_input_camera, validate_camera_spec


@lru_cache(maxsize=4096)
def _unit_innovation(key: tuple[int, ...], frame_index: int, grid_shape: tuple[int, int]) -> tuple[float, np.ndarray]:
    """The unit innovations (scale, distortion grid) of one frame of the persistent error.

    Cached: each frame's value sums the innovations of the last 5 time constants, and all but
    one of them were already drawn for the previous frame."""
    rng = np.random.default_rng([*key, frame_index])
    scale = float(rng.standard_normal())
    grid = rng.standard_normal(size=grid_shape)
    grid.flags.writeable = False
    return scale, grid


@dataclass(frozen=True)
class ErrorModel:
    """Parameters of the log-depth error model (see the module docstring)."""

    reference_depth_m: float = 2.5
    compression: float = 1.0  # b: 1 keeps the depth range, < 1 compresses it
    near_floor_m: float = 0.0  # soft floor: sqrt(g^2 + f^2), the network rarely predicts closer
    near_knee_m: float = 0.0  # nearer than the knee, depth is compressed towards it ...
    near_compression: float = 1.0  # ... with this exponent: d = knee * (g / knee)^c (1: none)
    near_max_factor: float = float("inf")  # ... reading at most this many times too far
    far_knee_m: float = 0.0  # farther than this knee, depth is compressed towards it ...
    far_compression: float = 1.0  # ... with this exponent: d = knee * (g / knee)^c (1: none)
    scale_log_mean: float = 0.0
    scale_log_sigma: float = 0.0
    distortion_log_sigma: float = 0.0
    distortion_grid: tuple[int, int] = (3, 4)  # rows, columns of the coarse random grid
    pixel_log_sigma: float = 0.0
    blobs_per_view: float = 0.0  # Poisson mean
    blob_radius_range: tuple[float, float] = (0.08, 0.2)  # share of the image diagonal
    blob_log_mean: float = 0.0
    blob_log_sigma: float = 0.0
    blob_near_quantile: float = 1.0  # blob centres among the nearest share of pixels (1: anywhere)
    blob_depth_gate: float = float("inf")  # a blob fades out on pixels farther than gate x its centre's depth
    min_depth_m: float = 1e-3
    max_depth_m: float = float("inf")
    # Frames over which the scale error and the distortion persist (AR(1) time constant); 0: a
    # new draw every frame. A network's error is a function of the image, and consecutive frames
    # are nearly the same image, so its error on a scene persists while the view changes slowly.
    correlation_frames: float = 0.0

    def slow_terms(self, key: Sequence[int], frame_index: int) -> tuple[float, np.ndarray]:
        """The scale error s and distortion grid D of ``frame_index`` for ``correlation_frames`` > 0.

        A pure function of (``key``, ``frame_index``), so any estimator built with the same seed
        gives a view the same error whatever it saw before: x_n = sum_j rho^j e_(n-j) over the
        last 5 time constants of unit innovations e_m (drawn from ``key`` + m), normalised to the
        stationary variance. Consecutive frames correlate with rho = exp(-1 / correlation_frames).
        """
        rho = float(np.exp(-1.0 / self.correlation_frames))
        window = min(int(np.ceil(5 * self.correlation_frames)), int(frame_index) + 1)
        weights = rho ** np.arange(window)
        weights /= np.sqrt(np.sum(weights**2))
        units = [_unit_innovation(tuple(int(k) for k in key), int(frame_index) - j, tuple(self.distortion_grid))
                 for j in range(window)]
        scale_units = np.array([u[0] for u in units])
        grid_units = np.stack([u[1] for u in units])
        scale = self.scale_log_mean + self.scale_log_sigma * float(weights @ scale_units)
        grid = self.distortion_log_sigma * np.tensordot(weights, grid_units, axes=1)
        return scale, grid.astype(np.float32)

    def apply(self, ground_truth_m: np.ndarray, rng: np.random.Generator,
              slow: Optional[tuple[float, np.ndarray]] = None) -> np.ndarray:
        """Corrupted copy of ``ground_truth_m`` (HxW float32, NaN stays NaN).

        ``slow``: the frame's (scale error, distortion grid) from :meth:`slow_terms`; drawn from
        ``rng`` when not given.
        """
        # float32 throughout: the error model's own spread dwarfs the rounding.
        g = np.asarray(ground_truth_m, dtype=np.float32)
        h, w = g.shape
        valid = np.isfinite(g) & (g > 0)
        g_safe = np.where(valid, g, np.float32(1.0))
        if self.near_floor_m > 0:
            g_safe = np.sqrt(g_safe * g_safe + np.float32(self.near_floor_m**2))
        log_ref = np.float32(np.log(self.reference_depth_m))
        log_d = log_ref + np.float32(self.compression) * (np.log(g_safe) - log_ref)
        if self.near_knee_m > 0 and self.near_compression != 1.0:
            # Near field read too far by a factor (knee / g)^(1 - c) that grows slowly as g shrinks.
            near = np.float32(1.0 - self.near_compression) * np.maximum(np.float32(np.log(self.near_knee_m)) - np.log(g_safe), 0)
            if np.isfinite(self.near_max_factor):
                np.minimum(near, np.float32(np.log(self.near_max_factor)), out=near)
            log_d += near
        if self.far_knee_m > 0 and self.far_compression != 1.0:
            log_d += np.float32(self.far_compression - 1.0) * np.maximum(np.log(g_safe) - np.float32(np.log(self.far_knee_m)), 0)
        # Draw every random number in a fixed order so a profile is reproducible.
        if slow is None:
            scale = rng.normal(self.scale_log_mean, self.scale_log_sigma) if self.scale_log_sigma > 0 else self.scale_log_mean
            grid = None
            if self.distortion_log_sigma > 0:
                grid = rng.normal(0.0, self.distortion_log_sigma, size=self.distortion_grid).astype(np.float32)
        else:
            scale, grid = slow
        log_d += np.float32(scale)
        if grid is not None and self.distortion_log_sigma > 0:
            log_d += cv2.resize(np.asarray(grid, dtype=np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        if self.pixel_log_sigma > 0:
            log_d += rng.standard_normal(size=(h, w), dtype=np.float32) * np.float32(self.pixel_log_sigma)
        if self.blobs_per_view > 0:
            log_d += self._blobs(g_safe, valid, rng)
        d = np.exp(log_d, out=log_d)
        np.clip(d, self.min_depth_m, self.max_depth_m, out=d)
        d[~valid] = np.nan
        return d

    def _blobs(self, g: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        h, w = g.shape
        out = np.zeros((h, w), dtype=np.float32)
        count = int(rng.poisson(self.blobs_per_view))
        if count == 0 or not valid.any():
            return out
        diag = float(np.hypot(h, w))
        # Monocular networks fail most on near, plain surfaces filling the view: blob centres
        # are drawn among the nearest pixels.
        limit = np.quantile(g[valid][::7], self.blob_near_quantile) if self.blob_near_quantile < 1 else np.inf
        candidates = np.flatnonzero(valid & (g <= limit))
        for _ in range(count):
            centre = candidates[rng.integers(len(candidates))]
            cy, cx = centre // w + rng.uniform(-0.5, 0.5), centre % w + rng.uniform(-0.5, 0.5)
            radius = rng.uniform(*self.blob_radius_range) * diag
            amplitude = rng.normal(self.blob_log_mean, self.blob_log_sigma)
            # Only the blob's bounding box is touched.
            y0, y1 = max(0, int(cy - radius)), min(h, int(cy + radius) + 1)
            x0, x1 = max(0, int(cx - radius)), min(w, int(cx + radius) + 1)
            if y0 >= y1 or x0 >= x1:
                continue
            ys = (np.arange(y0, y1, dtype=np.float32) - np.float32(cy))[:, None]
            xs = (np.arange(x0, x1, dtype=np.float32) - np.float32(cx))[None, :]
            r = np.sqrt(ys * ys + xs * xs) / np.float32(radius)
            # A disc with a soft rim (weight 1 inside 0.7 r, falling to 0 at r).
            weight = np.clip((1.0 - r) / np.float32(0.3), 0.0, 1.0)
            if np.isfinite(self.blob_depth_gate):
                # The failure stays on the near surface it started on: full weight up to the
                # centre's depth, fading to 0 at gate x that depth (farther surfaces behind it).
                g_c = float(g.flat[centre])
                gate = np.float32(self.blob_depth_gate * g_c)
                weight *= np.clip((gate - g[y0:y1, x0:x1]) / np.float32((self.blob_depth_gate - 1.0) * g_c), 0.0, 1.0)
            out[y0:y1, x0:x1] += np.float32(amplitude) * weight
        return out


NO_NOISE = ErrorModel()

# Fitted (Nelder-Mead, as bench/calibrate_oracle.py --sim --fit) on the ground truth of closed-loop
# flights of configs/default.yaml (straight hallway, T-intersection, curved hallway; two flights
# each) flown with a previous round's profile, scored up to 10 m as eval-depth does.
ZOEDEPTH_PROFILE = ErrorModel(
    reference_depth_m=2.5,
    compression=1.0,
    near_knee_m=2.01,
    near_compression=0.353,
    near_max_factor=3.41,
    far_knee_m=4.56,
    far_compression=0.761,
    scale_log_mean=0.0,
    scale_log_sigma=0.163,
    distortion_log_sigma=0.052,
    distortion_grid=(3, 4),
    pixel_log_sigma=0.021,
    blobs_per_view=0.41,
    blob_radius_range=(0.25, 0.35),
    blob_log_mean=1.63,
    blob_log_sigma=0.3,
    blob_near_quantile=0.1,
    blob_depth_gate=1.75,
    min_depth_m=1e-3,
    max_depth_m=10.0,
    correlation_frames=8.0,  # 2 s at the simulator's 4 Hz (an assumption: Table 1 is per image and cannot tell)
)

PROFILES = {"none": NO_NOISE, "zoedepth": ZOEDEPTH_PROFILE}


def envelope_of(model: ErrorModel, source: str) -> DepthErrorEnvelope:
    """The error envelope an error model implies: log sigma of the scale, distortion and pixel
    terms together (independent normals); the near-field law as modelled; the clip range. The
    blobs are outliers (outside any envelope: the map's weights and the monitor's union over
    frames handle them); far-field compression only shortens readings (inside the envelope)."""
    sigma = float(np.sqrt(model.scale_log_sigma**2 + model.distortion_log_sigma**2 + model.pixel_log_sigma**2))
    law = model.near_knee_m > 0 and model.near_compression < 1.0
    max_factor = model.near_max_factor if np.isfinite(model.near_max_factor) else 1e3
    return DepthErrorEnvelope(
        log_sigma=sigma, near_knee_m=model.near_knee_m if law else 0.0,
        near_exponent=model.near_compression if law else 1.0, near_max_factor=max(1.0, float(max_factor)) if law else 1.0,
        min_depth_m=float(model.min_depth_m), max_depth_m=float(model.max_depth_m), source=source)


class OracleParams(Params):
    """The oracle's params (``OracleDepth.Params``)."""

    noise: Literal["none", "zoedepth"] = Field(
        "zoedepth", description="Error profile: 'none' (exact) or 'zoedepth' (calibrated to the paper's Table 1)."
    )
    input_camera: Annotated[CameraSpec, AfterValidator(validate_camera_spec)] = Field(
        "kinect", description="Camera the views are rendered in: a named camera (kinect) or a camera dict."
    )
    correlation_frames: Optional[float] = Field(
        None, ge=0,
        description="Frames over which the scale error and distortion persist (0: independent frames); null: the profile's.",
    )


class OracleDepth(DepthEstimator[OracleParams]):
    """Ground-truth depth of the view, optionally corrupted like ZoeDepth's (``noise: zoedepth``)."""

    requires = frozenset({GROUND_TRUTH})

    Params = OracleParams

    def __init__(self, params: Optional[OracleParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        self._camera = resolve_input_camera(self.params.input_camera)
        self.error_model = PROFILES[self.params.noise]
        if self.params.correlation_frames is not None:
            self.error_model = replace(self.error_model, correlation_frames=float(self.params.correlation_frames))
        # One base seed from the run seed; each view derives its own generator from it.
        self._base_seed = int(self.context.rng("oracle-depth").integers(0, 2**63 - 1))

    @property
    def input_camera(self) -> PinholeCamera:
        return self._camera

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        return envelope_of(self.error_model, f"oracle noise {self.params.noise!r}: its own error model")

    def rng_for(self, view: View) -> np.random.Generator:
        return np.random.default_rng([self._base_seed, int(view.frame_index), int(view.view_index)])

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        check_view_image(view, "oracle depth")
        gt = view.ground_truth_depth_m
        if gt is None:
            raise InputError(
                "oracle depth: the view carries no ground-truth depth; the oracle needs a vehicle that "
                "provides ground_truth (the simulator, or a dataset with depth)"
            )
        gt = np.asarray(gt)
        if gt.shape != view.camera.shape:
            raise InputError(f"oracle depth: ground-truth depth of shape {gt.shape} does not match the view camera {view.camera.shape}")
        if self.params.noise == "none":
            depth = gt.astype(np.float32, copy=True)
            depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
        else:
            slow = None
            if self.error_model.correlation_frames > 0:
                # Its own stream (the trailing 1), apart from rng_for's per-frame draws.
                slow = self.error_model.slow_terms((self._base_seed, int(view.view_index), 1), int(view.frame_index))
            depth = self.error_model.apply(gt, self.rng_for(view), slow)
        return DepthImage(depth, view.camera)
