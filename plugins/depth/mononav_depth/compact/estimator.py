"""``compact``: metric depth from one image with the compact network trained by train-depth.

By default it loads the model shipped in this distribution (``models/compact-hallway-v2``,
its MODEL_CARD.md says on what it was trained and what it measured); ``checkpoint`` takes any
model folder that ``mononav train-depth`` wrote (``OUT/model``). The input camera is the one
the model was trained for (read from its model.json), so ``retarget.camera: auto`` renders the
views the network expects.

With ``stereo`` (the ``multiview`` estimator's parameters) the network is fused with plane-sweep
stereo on the same view: the network gives depth everywhere (so the flight is never blind, even
turning in place where stereo has no parallax), and where stereo finds confirmed matches its
metric depth corrects the network's per-frame scale (``fusion: scale``, the median ratio, bounded
by ``max_scale_correction``) and, with ``fusion: replace``, also replaces the network's values.

Backends: the same inference path as the transformers estimators (``inference_backends``):
torch eager, or an ONNX export run by ONNX Runtime or OpenVINO, cached by what it was exported
from. ``backend: auto`` takes OpenVINO when installed (the fastest on CPU here,
docs/perception.md), else ONNX Runtime, else torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar, Literal, Optional, Sequence

import numpy as np
from pydantic import Field

from mononav_core.camera import PinholeCamera
from mononav_core.depth_envelope import DepthErrorEnvelope
from mononav_core.errors import InputError
from mononav_core.interfaces import Context, DepthEstimator, Params
from mononav_core.types import DepthImage, View

from ..common import check_view_image
from ..multiview import MultiViewParams
from .artifact import read_model_folder, shipped_model_dir

__all__ = ["CompactParams", "CompactDepthEstimator", "resolve_backend"]


class CompactParams(Params):
    checkpoint: Optional[str] = Field(
        None, description="Model folder written by `mononav train-depth` (OUT/model), relative to the config file; "
        "default: the model shipped with mononav-depth (compact-hallway-v2; v1, its start, ships beside it).",
    )
    backend: Literal["auto", "torch", "onnxruntime", "openvino"] = Field(
        "auto", description="Where the network runs; auto: openvino if installed, else onnxruntime, else torch."
    )
    precision: Literal["fp32", "bf16", "int8"] = Field(
        "fp32", description="fp32; bf16 (torch / openvino on CPUs with bf16 instructions); int8 (onnxruntime, quantised weights)."
    )
    threads: int = Field(0, ge=0, description="Inference threads (0: the backend's default). torch: process-wide.")
    warmup_runs: int = Field(2, ge=0, description="Inferences run at construction, so the first frame is not slow.")
    cache_dir: Optional[str] = Field(
        None, description="Folder of exported networks (default $MONONAV_CACHE_DIR/depth-export or ~/.cache/mononav/depth-export)."
    )
    stereo: Optional[MultiViewParams] = Field(
        None, description="Fuse with multiview plane-sweep stereo on the same views (its parameters; {} for its defaults)."
    )
    fusion: Literal["scale", "replace"] = Field(
        "scale", description="With stereo: scale = correct the network's scale by the stereo matches; replace = also "
        "take the stereo depth where it has confirmed matches."
    )
    max_scale_correction: float = Field(1.3, ge=1.0, le=3.0, description="With stereo: bound of the per-frame scale factor.")
    min_stereo_pixels: int = Field(200, ge=1, description="With stereo: fewer confirmed matches than this leave the network's depth as it is.")


def resolve_backend(backend: str) -> str:
    """The backend ``auto`` stands for on this machine."""
    if backend != "auto":
        return backend
    for name in ("openvino", "onnxruntime"):
        try:
            __import__(name)
        except ImportError:
            continue
        return name
    return "torch"


class CompactDepthEstimator(DepthEstimator[CompactParams]):
    """The compact network on the view in its training camera: metric depth, NaN where it has none."""

    name: ClassVar[str] = "compact"
    Params: ClassVar[type[CompactParams]] = CompactParams

    @classmethod
    def combination_test_params(cls):
        if not (shipped_model_dir() / "model.json").is_file():
            # A source checkout before `mononav train-depth` has produced the shipped model.
            return f"no shipped model at {shipped_model_dir()} (train one: docs/training.md)"
        return {"warmup_runs": 0, "backend": "torch"}

    def __init__(self, params: Optional[CompactParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        try:
            import torch
        except ImportError:
            raise InputError("depth 'compact' needs torch: pip install 'mononav-depth[learned]' (CPU: torch==2.13.0)") from None
        self.torch = torch
        folder = self.context.resolve_path(p.checkpoint) if p.checkpoint else shipped_model_dir()
        self.model_folder = read_model_folder(folder)
        self._camera = self.model_folder.input_camera
        network = self.model_folder.load_network() if resolve_backend(p.backend) == "torch" else None  # runtimes: only the export child loads it
        self.backend = resolve_backend(p.backend)
        precision = p.precision
        from ..export_cache import default_cache_dir
        from ..inference_backends import check_backend_precision, compact_export_source, make_runner

        try:
            check_backend_precision(self.backend, precision)
        except ValueError as exc:
            raise InputError(f"depth.precision: {exc}") from None
        cam = self._camera
        cache_dir = Path(self.context.resolve_path(p.cache_dir)) if p.cache_dir else default_cache_dir()
        self.net, self.export_path, self.exported_now = make_runner(
            model=_PredictedDepth(network) if network is not None else None, source=compact_export_source(self.model_folder), backend=self.backend, precision=precision, device=torch.device("cpu"),
            input_shape=(1, 3, cam.height, cam.width), threads=p.threads, compile_model=False, channels_last=False,
            cache_dir=cache_dir, checkpoint=str(self.model_folder.folder), label="compact",
            fingerprint=lambda: self.model_folder.weights_sha256,
        )
        for _ in range(p.warmup_runs):
            self._predict(np.zeros((cam.height, cam.width, 3), np.uint8))
        self.stereo = None
        if p.stereo is not None:
            from ..multiview import MultiViewStereoDepth

            self.stereo = MultiViewStereoDepth(p.stereo, self.context)
            self.history_frames = self.stereo.history_frames
        self.last_scale = 1.0

    @property
    def input_camera(self) -> PinholeCamera:
        return self._camera

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        return self.model_folder.error_envelope

    def _predict(self, image: np.ndarray) -> np.ndarray:
        torch = self.torch
        x = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32) / 255.0)[None]
        out = self.net(x)
        return np.ascontiguousarray(out.detach().to("cpu", torch.float32).numpy()[0], dtype=np.float32)

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        image = check_view_image(view, self.name)
        if view.camera.shape != self._camera.shape:
            raise InputError(
                f"compact: the view is {view.camera.width}x{view.camera.height} but the model "
                f"{self.model_folder.name} was trained for {self._camera.width}x{self._camera.height}; "
                f"set retarget.camera: auto"
            )
        depth = self._predict(image)
        depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
        if self.stereo is not None:
            depth = self._fuse(depth, self.stereo.estimate(view, history).depth_m)
        return DepthImage(depth, view.camera)

    def _fuse(self, network_m: np.ndarray, stereo_m: np.ndarray) -> np.ndarray:
        p = self.params
        matched = np.isfinite(stereo_m) & np.isfinite(network_m)
        self.last_scale = 1.0
        if int(matched.sum()) < p.min_stereo_pixels:
            return network_m
        ratio = float(np.median(stereo_m[matched] / network_m[matched]))
        self.last_scale = float(np.clip(ratio, 1.0 / p.max_scale_correction, p.max_scale_correction))
        out = network_m * np.float32(self.last_scale)
        if p.fusion == "replace":
            out[matched] = stereo_m[matched]
        return out.astype(np.float32)


def _PredictedDepth(network):
    """The network behind the transformers-style call the shared runners make
    (``model(pixel_values=x).predicted_depth``), so one inference path serves every estimator."""
    from ..inference_backends import _predicted_depth_module

    return _predicted_depth_module(network)
