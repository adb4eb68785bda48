"""``zoedepth``: ZoeD_N (metric depth trained on NYU Depth v2) through transformers.

ZoeD_N was trained on Kinect images, so its views are rendered in the Kinect camera by
default. The image processor reflect-pads the image by ``int(sqrt(size/2) * 3)`` pixels per
side before resizing (ZoeDepth's own fix for border artefacts); the prediction is resized back
to the padded size and cropped, with torch only. ZoeDepth's ``infer_pil`` averaged the
prediction of the horizontally flipped image by default; ``flip_augmentation`` does the same.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np
from pydantic import Field

from mononav_core.depth_envelope import DepthErrorEnvelope

from .oracle import ZOEDEPTH_PROFILE, envelope_of
from .transformers_runtime import TransformersDepthEstimator, TransformersParams, load_pretrained, resize_depth

# ZoeDepth pads each side by int(sqrt(side / 2) * 3) (transformers' ZoeDepth image processor).
_PAD_FACTOR = 3


def zoedepth_padding(height: int, width: int) -> tuple[int, int]:
    return int(np.sqrt(height / 2) * _PAD_FACTOR), int(np.sqrt(width / 2) * _PAD_FACTOR)


class ZoeDepthParams(TransformersParams):
    """ZoeDepth's params (``ZoeDepthEstimator.Params``)."""

    checkpoint: str = Field("Intel/zoedepth-nyu", min_length=1, description="Hub id (ZoeD_N) or a local folder.")
    flip_augmentation: bool = Field(True, description="Average with the flipped image's prediction (ZoeDepth's infer_pil default).")


class ZoeDepthEstimator(TransformersDepthEstimator[ZoeDepthParams]):
    """ZoeD_N metric depth; views in the Kinect camera unless ``input_camera`` says otherwise."""

    name: ClassVar[str] = "zoedepth"

    @classmethod
    def _save_tiny_checkpoint(cls, folder):
        from .tiny_models import save_tiny_zoedepth

        return save_tiny_zoedepth(folder)

    Params = ZoeDepthParams

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        # ZoeD_N on the MAV camera, through the oracle's zoedepth profile (fitted to the MonoNav
        # paper's Table 1, docs/perception.md); its metric bins end at 10 m (transformers'
        # ZoeDepthConfig bin_configurations for NYU).
        return replace(envelope_of(ZOEDEPTH_PROFILE, ""), min_depth_m=0.0, max_depth_m=10.0,
                       source="ZoeD_N: the oracle's zoedepth profile, fitted to the MonoNav paper's Table 1")

    def _load(self):
        from transformers import ZoeDepthForDepthEstimation
        from transformers.models.zoedepth.image_processing_pil_zoedepth import ZoeDepthImageProcessorPil

        return load_pretrained(ZoeDepthForDepthEstimation, ZoeDepthImageProcessorPil, self.params.checkpoint, self.context, self.dtype)

    def _predict(self, image: np.ndarray):
        torch = self.torch
        h, w = image.shape[:2]
        pixel_values = self._pixel_values(image)
        depth = self.net(pixel_values)
        if self.params.flip_augmentation:
            flipped = self.net(torch.flip(pixel_values, dims=[-1]))
            depth = (depth + torch.flip(flipped, dims=[-1])) / 2
        depth = depth[0].to(torch.float32)
        if getattr(self.processor, "do_pad", True):
            pad_h, pad_w = zoedepth_padding(h, w)
            depth = resize_depth(depth, (h + 2 * pad_h, w + 2 * pad_w))
            return depth[pad_h : pad_h + h, pad_w : pad_w + w]
        return resize_depth(depth, (h, w))
