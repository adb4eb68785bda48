"""``depth-anything``: Depth Anything V2 metric depth through transformers.

The default checkpoint is the indoor metric model (fine-tuned on Hypersim, depth up to 20 m).
The DPT image processor resizes to a multiple of the 14-pixel patch keeping the aspect ratio;
the prediction is resized back to the view with torch. The views use the Kinect camera by
default, like ZoeD_N; set ``input_camera`` to render them in another pinhole camera.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np
from pydantic import Field

from mononav_core.depth_envelope import DepthErrorEnvelope

from .oracle import ZOEDEPTH_PROFILE, envelope_of
from .transformers_runtime import TransformersDepthEstimator, TransformersParams, load_pretrained, resize_depth


class DepthAnythingParams(TransformersParams):
    """Depth Anything V2's params (``DepthAnythingEstimator.Params``)."""

    checkpoint: str = Field(
        "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf", min_length=1,
        description="Hub id of a Depth Anything V2 metric checkpoint, or a local folder.",
    )


class DepthAnythingEstimator(TransformersDepthEstimator[DepthAnythingParams]):
    """Depth Anything V2 metric (indoor by default)."""

    name: ClassVar[str] = "depth-anything"

    @classmethod
    def _save_tiny_checkpoint(cls, folder):
        from .tiny_models import save_tiny_depth_anything

        # A random metric head answers about half of max_depth everywhere: 6 m keeps that inside
        # the maps' 7 m depth range, so the combination episode has something to fuse.
        return save_tiny_depth_anything(folder, max_depth_m=6)

    Params = DepthAnythingParams

    def _load(self):
        from transformers import AutoModelForDepthEstimation
        from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

        model, processor = load_pretrained(
            AutoModelForDepthEstimation, DPTImageProcessorPil, self.params.checkpoint, self.context, self.dtype
        )
        kind = getattr(model.config, "depth_estimation_type", None)
        if kind != "metric":
            from mononav_core.errors import InputError

            raise InputError(
                f"depth-anything: checkpoint {self.params.checkpoint!r} predicts {kind or 'unknown'} depth; "
                f"a metric checkpoint is needed (e.g. depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf)"
            )
        self._max_depth_m = float(getattr(model.config, "max_depth", 0) or 0) or None
        return model, processor

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        # Not measured here (no pretrained weights can be fetched on our machines): the ZoeD_N
        # envelope is assumed for a metric network trained on indoor scenes; the range is the
        # checkpoint's metric head (config.max_depth: 20 m for the Hypersim-trained indoor models).
        top = getattr(self, "_max_depth_m", None)
        return replace(envelope_of(ZOEDEPTH_PROFILE, ""), min_depth_m=0.0, max_depth_m=top if top else float("inf"),
                       source="assumed: the ZoeD_N envelope (Depth Anything V2 not measured here)")

    def _predict(self, image: np.ndarray):
        torch = self.torch
        h, w = image.shape[:2]
        depth = self.net(self._pixel_values(image))
        return resize_depth(depth[0].to(torch.float32), (h, w))
