"""``multiview``: weight-free metric depth by plane-sweep multi-view stereo on the CPU.

The current view is the reference; up to ``source_views`` earlier views of the same view slot,
chosen by baseline and viewing angle (mvs_sources), are warped onto fronto-parallel planes of
the reference camera at depths uniform in inverse depth, and compared with zero-mean NCC over
a window (mvs_cost). The least aggregated cost gives the depth (refined by a parabola); a pixel
keeps it only if every test passes (mvs_validity), otherwise it is NaN:

- texture: the reference window's intensity standard deviation reaches ``min_texture_std``;
- match quality: the best NCC reaches ``min_ncc``;
- uniqueness: the best cost is below ``uniqueness_ratio`` times the best other local minimum;
- range: the best hypothesis is not at either end of [min_depth_m, max_depth_m];
- parallax: in at least one source a one-pixel matching error moves the depth by at most
  ``max_relative_error_per_px`` (fails near the focus of expansion and under pure rotation);
- agreement: ``min_confirming_sources`` (default 2) sources with parallax, each matched on
  its own, put their match within ``agreement_px`` of the chosen depth's projection, and no
  source objects: none has a good match of its own elsewhere, and none that sees the point at
  the chosen depth with parallax fails to confirm it. A frame with fewer usable sources than
  that gets no depth: one source cannot tell a wrong pose from a wrong depth;
- region size: what passes is kept only in connected regions of at least ``min_region_px``
  pixels (a speckle filter: wrong matches that pass every test are small islands).

Poses are the odometry estimates carried by the views; they are used as given, and errors in
them show up as failed tests (fewer valid pixels), not as guessed depth.
"""

from __future__ import annotations

from typing import Optional, Sequence

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from mononav_core.camera import PinholeCamera
from mononav_core.depth_envelope import DepthErrorEnvelope
from mononav_core.geometry import is_rigid
from mononav_core.interfaces import DepthEstimator, Params
from mononav_core.types import DepthImage, View

from .mvs_cost import (
    ReferenceStatistics,
    ZnccSweep,
    inverse_depth_hypotheses,
    mean_of_measured,
    plane_sweep_homographies,
    to_gray,
)
from .mvs_sources import SourceChoice, choose_sources
from .mvs_validity import (
    parallax_gain_and_visibility,
    remove_small_regions,
    source_pixel_distance,
    source_projection_terms,
    StreamingWinner,
    visible_hypothesis_range,
    volume_gather,
)


class InputCameraParams(BaseModel):
    """A pinhole camera to ask the retargeting step for (instead of the vehicle camera's own)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0, description="Focal length in pixels.")
    fy: Optional[float] = Field(None, gt=0, description="Defaults to fx.")
    cx: Optional[float] = Field(None, description="Defaults to the image centre (width - 1) / 2.")
    cy: Optional[float] = Field(None, description="Defaults to the image centre (height - 1) / 2.")

    def camera(self) -> PinholeCamera:
        return PinholeCamera(
            self.width,
            self.height,
            self.fx,
            self.fy if self.fy is not None else self.fx,
            self.cx if self.cx is not None else (self.width - 1) / 2.0,
            self.cy if self.cy is not None else (self.height - 1) / 2.0,
        )


class MultiViewParams(Params):
    resolution: tuple[int, int] = Field(
        (320, 240), description="[width, height] the stereo runs at; views of another size are resampled."
    )
    input_camera: Optional[InputCameraParams] = Field(
        None, description="Pinhole camera wanted from the retargeting step; null = the vehicle camera undistorted."
    )
    min_depth_m: float = Field(0.3, gt=0, description="Nearest depth hypothesis (m).")
    max_depth_m: float = Field(7.0, gt=0, description="Farthest depth hypothesis (m).")
    hypotheses: int = Field(64, ge=8, le=512, description="Depth planes, uniform in inverse depth.")
    history_frames: int = Field(8, ge=1, le=64, description="Earlier views of the same slot to keep for source choice.")
    source_views: int = Field(2, ge=1, le=8, description="Sources matched against the reference view.")
    min_baseline_m: float = Field(0.05, gt=0, description="Sources closer than this to the reference are skipped.")
    max_baseline_m: float = Field(1.2, gt=0, description="Sources farther than this are skipped.")
    target_baseline_m: float = Field(0.3, gt=0, description="Preferred baseline (sources closest to it in log scale win).")
    max_view_angle_deg: float = Field(25.0, gt=0, le=90, description="Sources rotated more than this are skipped.")
    window_px: int = Field(11, ge=3, le=31, description="Side of the NCC window (odd, pixels at the stereo resolution).")
    presmooth_sigma_px: float = Field(0.8, ge=0, description="Gaussian blur before matching (sensor noise, aliasing); 0 = none.")
    min_texture_std: float = Field(0.005, ge=0, description="Least intensity std in the window (intensities in [0, 1]).")
    min_ncc: float = Field(0.6, ge=-1, le=1, description="Least zero-mean NCC of the best match.")
    uniqueness_ratio: float = Field(
        0.8, gt=0, le=1, description="Best cost must be below this times the best other local minimum's cost."
    )
    max_relative_error_per_px: float = Field(
        0.15, gt=0, description="Largest relative depth change a one-pixel matching error may cause (parallax test)."
    )
    require_agreement: bool = Field(True, description="Sources with parallax must agree on the depth, each matched alone.")
    agreement_px: float = Field(
        1.0, gt=0, description="Agreement test: largest distance (pixels in the source) between a source's own match and the chosen depth's."
    )
    min_region_px: int = Field(
        200,
        ge=0,
        description="Connected regions of kept depth smaller than this (pixels at the stereo resolution) are "
        "dropped as wrong matches (speckle filter); 0 = keep every region.",
    )
    region_step_inv_m: float = Field(
        0.15, gt=0, description="Neighbours whose inverse depths differ by at most this (1/m) are one region."
    )
    min_confirming_sources: int = Field(
        2,
        ge=1,
        description="Sources that must confirm a depth; a frame with fewer usable sources gets none. "
        "1 accepts single-source depth, which a wrong pose can make confidently wrong.",
    )

    @model_validator(mode="after")
    def _check(self):
        if self.min_depth_m >= self.max_depth_m:
            raise ValueError(f"min_depth_m ({self.min_depth_m}) must be below max_depth_m ({self.max_depth_m})")
        if self.min_baseline_m >= self.max_baseline_m:
            raise ValueError(f"min_baseline_m ({self.min_baseline_m}) must be below max_baseline_m ({self.max_baseline_m})")
        if self.require_agreement and self.source_views < self.min_confirming_sources:
            raise ValueError(
                f"source_views ({self.source_views}) is below min_confirming_sources ({self.min_confirming_sources}): "
                "no frame could get depth; set min_confirming_sources: 1 to accept single-source depth"
            )
        return self

    @field_validator("window_px")
    @classmethod
    def _odd_window(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("must be odd (a window centred on its pixel)")
        return v

    @field_validator("resolution")
    @classmethod
    def _resolution(cls, v: tuple[int, int]) -> tuple[int, int]:
        if v[0] < 16 or v[1] < 16:
            raise ValueError("resolution must be at least [16, 16] ([width, height])")
        return v


# Normal-equivalent log-depth sigma at the 99th percentile of |log(d / g)| of kept pixels,
# measured before the region-size test existed: that test removes mostly gross outliers
# (docs/multiview.md), so the declared spread is, if anything, wider than today's output has.
MEASURED_LOG_SIGMA = 0.147
MEASURED_SOURCE = ("measured on held-out worlds 1000-1002 (straight, curved, T; 14.5 M kept pixels, truth < 10 m): "
                   "normal-equivalent sigma at the 99th percentile of |log(d / g)| (p95: 0.113, median bias +0.019): "
                   "python bench/fit_depth_envelope.py configs/sim-multiview.yaml --seeds 1000 1001 1002 "
                   "--families straight-hallway curved-hallway t-intersection")


class MultiViewStereoDepth(DepthEstimator[MultiViewParams]):
    """Plane-sweep multi-view stereo from the view history and its (estimated) poses."""

    Params = MultiViewParams
    history_frames = 8  # the default of MultiViewParams.history_frames; instances use their params

    def __init__(self, params: Optional[MultiViewParams] = None, context=None):
        super().__init__(params, context)
        p: MultiViewParams = self.params
        self.history_frames = p.history_frames
        self.depths_m = inverse_depth_hypotheses(p.min_depth_m, p.max_depth_m, p.hypotheses)
        self.inverse_depths = 1.0 / self.depths_m
        self.last_diagnostics: dict = {}

    @property
    def input_camera(self) -> Optional[PinholeCamera]:
        c = self.params.input_camera
        return None if c is None else c.camera()

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        # Geometry, not a network: no near-field law. The spread is measured on the pixels the
        # validity checks keep (bench/fit_depth_envelope.py, docs/perception.md); the range is the
        # sweep's, as no hypothesis lies outside it.
        return DepthErrorEnvelope(log_sigma=MEASURED_LOG_SIGMA, min_depth_m=self.params.min_depth_m,
                                  max_depth_m=self.params.max_depth_m, source=MEASURED_SOURCE)

    # -- preparation ---------------------------------------------------------------------------
    def _compute_camera(self, camera: PinholeCamera) -> PinholeCamera:
        w, h = self.params.resolution
        return camera if camera.shape == (h, w) else camera.scaled(w, h)

    @staticmethod
    def _check_image(view: View) -> None:
        img = view.image
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(
                f"frame {view.frame_index}: expected an HxWx3 uint8 RGB image, got dtype "
                f"{getattr(img, 'dtype', type(img).__name__)} shape {getattr(img, 'shape', '?')}"
            )
        if img.shape[:2] != view.camera.shape:
            raise ValueError(
                f"frame {view.frame_index}: image of shape {img.shape[:2]} does not match its camera {view.camera.shape}"
            )

    def _gray(self, view: View, camera: PinholeCamera) -> np.ndarray:
        self._check_image(view)
        gray = to_gray(view.image)
        if gray.shape != camera.shape:
            gray = cv2.resize(gray, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
        sigma = self.params.presmooth_sigma_px
        if sigma > 0:
            gray = cv2.GaussianBlur(gray, (0, 0), sigma)
        return gray

    # -- estimation ----------------------------------------------------------------------------
    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        p: MultiViewParams = self.params
        self.last_diagnostics = {"sources": [], "valid_fraction": 0.0}
        self._check_image(view)
        if not history or not is_rigid(view.T_world_camera):
            return DepthImage.invalid(view.camera)
        sources = choose_sources(
            view,
            list(history)[-p.history_frames :],
            p.source_views,
            p.min_baseline_m,
            p.max_baseline_m,
            p.target_baseline_m,
            p.max_view_angle_deg,
        )
        self.last_diagnostics["sources"] = [
            {"frame_index": s.view.frame_index, "baseline_m": round(s.baseline_m, 4), "angle_deg": round(s.view_angle_deg, 3)}
            for s in sources
        ]
        if not sources or (p.require_agreement and len(sources) < p.min_confirming_sources):
            # One source cannot be cross-checked: with a wrong pose (a yaw error in sideways
            # stereo is exactly a disparity offset) its depth would be confidently wrong.
            return DepthImage.invalid(view.camera)

        ref_camera = self._compute_camera(view.camera)
        ref = ReferenceStatistics(self._gray(view, ref_camera), p.window_px)
        depth = self._stereo(ref, ref_camera, sources)
        if depth.shape != view.camera.shape:
            # Nearest keeps NaN holes crisp (no blending of a depth with 'no estimate').
            depth = cv2.resize(depth, (view.camera.width, view.camera.height), interpolation=cv2.INTER_NEAREST)
        out = DepthImage(depth.astype(np.float32), view.camera)
        self.last_diagnostics["valid_fraction"] = float(out.valid.mean())
        return out

    def _stereo(self, ref: ReferenceStatistics, ref_camera: PinholeCamera, sources: list[SourceChoice]) -> np.ndarray:
        p: MultiViewParams = self.params
        n = len(self.depths_m)
        h, w = ref_camera.shape
        margin = p.window_px // 2
        sweeps, geometry = [], []
        for src in sources:
            src_camera = self._compute_camera(src.view.camera)
            a, b = source_projection_terms(ref_camera, src_camera, src.T_source_reference)
            first, last = visible_hypothesis_range(a, b, self.inverse_depths, src_camera, margin)
            H = plane_sweep_homographies(ref_camera, src_camera, src.T_source_reference, self.depths_m)
            sweeps.append(ZnccSweep(ref, self._gray(src.view, src_camera), H, first, last))
            geometry.append((src_camera, a, b))
        check = p.require_agreement and len(sweeps) > 1

        # Plane by plane, while each is in cache: every source's cost (kept for the neighbour
        # look-ups and the per-source winners) and their mean, streamed into the winners.
        volumes = [np.empty((n, h, w), dtype=np.float32) for _ in sweeps]
        overall = StreamingWinner((h, w), with_second=True)
        own = [StreamingWinner((h, w), with_second=False) for _ in sweeps] if check else []
        for k in range(n):
            planes = [sweep.plane(k, volume[k]) for sweep, volume in zip(sweeps, volumes)]
            overall.push(mean_of_measured(planes))
            for tracker, plane in zip(own, planes):
                tracker.push(plane)
        gathers = [volume_gather(v) for v in volumes]
        best = overall.finish(lambda kk: mean_of_measured([g(kk) for g in gathers]), self.inverse_depths)
        own_best = [t.finish(g, self.inverse_depths) for t, g in zip(own, gathers)]
        with np.errstate(divide="ignore"):
            depth = np.where(best.inverse_depth > 0, 1.0 / best.inverse_depth, np.nan)

        textured = ref.std >= p.min_texture_std
        matched = best.cost <= (1.0 - p.min_ncc)
        unique = best.cost < p.uniqueness_ratio * best.second_cost
        in_range = best.interior

        # Parallax and agreement, per source, at the aggregated depth. Each source is also matched
        # on its own; it "agrees" when its own good match lands within ``agreement_px`` of where
        # the chosen depth projects in it (in pixels, so a source with little parallax cannot
        # contradict what it cannot resolve). It "confirms" when it agrees with at least half
        # the parallax the parallax test asks for, and "objects" when its own good match lands
        # elsewhere, or when it sees the point at the chosen depth with full parallax yet does
        # not agree. A pixel needs ``min_confirming_sources`` confirmations and no objection: a
        # point only one source sees (image borders) cannot be cross-checked, so a wrong pose
        # there would go unnoticed.
        gain_needed = 1.0 / p.max_relative_error_per_px
        max_cost = 1.0 - p.min_ncc
        chosen_depth = np.nan_to_num(depth, nan=1.0)
        with_parallax = np.zeros((h, w), dtype=bool)
        confirmations = np.zeros((h, w), dtype=np.int32)
        objected = np.zeros((h, w), dtype=bool)
        for i, (src_camera, a, b) in enumerate(geometry):
            gain, seen = parallax_gain_and_visibility(a, b, chosen_depth, src_camera, margin)
            has_parallax = gain >= gain_needed
            with_parallax |= has_parallax
            if check:
                mine = own_best[i]
                good = mine.interior & (mine.cost <= max_cost)
                with np.errstate(divide="ignore", invalid="ignore"):
                    shift = source_pixel_distance(a, b, chosen_depth, 1.0 / mine.inverse_depth)
                agrees = good & (shift <= p.agreement_px)
                confirmations += agrees & (gain >= 0.5 * gain_needed)
                objected |= (good & ~agrees) | (seen & has_parallax & ~agrees)
        parallax = with_parallax
        agreement = ((confirmations >= p.min_confirming_sources) & ~objected) if check else np.ones((h, w), dtype=bool)

        valid = textured & matched & unique & in_range & parallax & agreement & np.isfinite(depth)
        kept = remove_small_regions(np.where(valid, depth, np.nan), p.min_region_px, p.region_step_inv_m)
        island = valid & ~np.isfinite(kept)
        total_px = float(h * w)
        self.last_diagnostics.update(
            {
                "fail_texture": round(float((~textured).sum()) / total_px, 4),
                "fail_match": round(float((~matched).sum()) / total_px, 4),
                "fail_unique": round(float((~unique).sum()) / total_px, 4),
                "fail_range": round(float((~in_range).sum()) / total_px, 4),
                "fail_parallax": round(float((~parallax).sum()) / total_px, 4),
                "fail_agreement": round(float((~agreement).sum()) / total_px, 4),
                "dropped_small_regions": round(float(island.sum()) / total_px, 4),
            }
        )
        return kept.astype(np.float32)
