"""Plumbing shared by the transformers-based depth estimators (ZoeDepth, Depth Anything).

Device and dtype choice, checkpoint resolution and loading with one-line errors, warm-up,
and the depth resize done with ``torch.nn.functional.interpolate`` (transformers' own
post-processing resizes with torchvision, which this project does not install).

Where the network runs (torch, ONNX Runtime, OpenVINO; precision, threads, input size) is
``inference_backends``; the estimators call ``self.net(pixel_values)`` whatever the backend.

Imported only when a config selects one of these estimators: it imports torch.
"""

from __future__ import annotations

import abc
import os
import re
import socket
import time
import warnings
from pathlib import Path
from typing import Annotated, ClassVar, Literal, Optional, Sequence
from urllib.parse import urlparse

import numpy as np
from pydantic import AfterValidator, Field, PositiveInt, field_validator, model_validator

from mononav_core.camera import PinholeCamera
from mononav_core.errors import InputError
from mononav_core.interfaces import Context, DepthEstimator, Params
from mononav_core.types import DepthImage, View

from .export_cache import default_cache_dir
from .inference_backends import check_backend_precision, make_runner
from .common import CameraSpec, check_view_image, resolve_input_camera, validate_camera_spec

# Files a local checkpoint folder must hold (transformers' save_pretrained layout).
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin", "pytorch_model.bin.index.json")
REQUIRED_CONTENTS = "config.json, model weights (model.safetensors or pytorch_model.bin) and preprocessor_config.json"
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


def import_torch():
    try:
        import torch
    except ImportError:
        raise InputError(
            "this depth estimator needs torch and transformers: pip install 'mononav-depth[learned]' "
            "(CPU: torch==2.13.0 from the CPU index; never torchvision)"
        ) from None
    return torch


def select_device(spec: str):
    """torch.device for ``auto`` (CUDA when present, else CPU), ``cpu``, ``cuda`` or ``cuda:N``."""
    torch = import_torch()
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(spec)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device: {spec!r} requested but CUDA is not available on this machine; use 'auto' or 'cpu'")
    return device


def select_dtype(half_precision: bool, device):
    """float16 on CUDA when asked; float32 otherwise (half on CPU is slow and not supported by every op)."""
    torch = import_torch()
    if half_precision and device.type != "cuda":
        warnings.warn("half_precision applies to CUDA only; running in float32 on the CPU", stacklevel=3)
        return torch.float32
    return torch.float16 if half_precision else torch.float32


def resolve_checkpoint(spec: str, context: Context) -> tuple[str, bool]:
    """(what to pass to from_pretrained, is_local_folder).

    A value that names an existing path (relative to the config folder) is a local folder; a
    value shaped like ``org/name`` that is not a path is a Hugging Face hub id; anything else
    is a folder that does not exist.
    """
    path = context.resolve_path(spec)
    if path.exists():
        return str(path), True
    looks_like_path = spec.startswith((".", "/", "~")) or "\\" in spec or spec.count("/") != 1
    if _HUB_ID.match(spec) and not looks_like_path:
        return spec, False
    raise InputError(f"checkpoint folder {path} does not exist; it should contain {REQUIRED_CONTENTS}")


def check_checkpoint_folder(folder: Path) -> None:
    if not folder.is_dir():
        raise InputError(f"checkpoint {folder} is not a folder; it should contain {REQUIRED_CONTENTS}")
    missing = [name for name in ("config.json", "preprocessor_config.json") if not (folder / name).is_file()]
    if not any((folder / name).is_file() for name in WEIGHT_FILES):
        missing.append("model weights (model.safetensors or pytorch_model.bin)")
    if missing:
        raise InputError(f"checkpoint folder {folder} lacks {', '.join(missing)}; it should contain {REQUIRED_CONTENTS}")


def hub_unreachable(timeout_s: float = 3.0) -> Optional[str]:
    """Why the Hugging Face hub cannot be reached (None when it can), checked quickly so a
    machine without network gets one line instead of a minute of download retries."""
    if os.environ.get("HF_HUB_OFFLINE", "").strip().lower() in ("1", "true", "yes", "on"):
        return "HF_HUB_OFFLINE is set"
    endpoint = os.environ.get("HF_ENDPOINT", "https://huggingface.co")
    host = urlparse(endpoint).hostname or "huggingface.co"
    port = urlparse(endpoint).port or (80 if endpoint.startswith("http:") else 443)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        return f"no network: {host} unreachable ({exc.strerror or type(exc).__name__})"
    return None


def load_pretrained(model_cls, processor_cls, spec: str, context: Context, dtype):
    """Load model and image processor from a folder or a hub id; InputError (one line) on failure."""
    source, local = resolve_checkpoint(spec, context)
    if local:
        check_checkpoint_folder(Path(source))
    try:
        if local:
            processor = processor_cls.from_pretrained(source, local_files_only=True)
            model = model_cls.from_pretrained(source, local_files_only=True, dtype=dtype)
        else:
            try:  # the local cache first: no network round trip when the weights are there
                processor = processor_cls.from_pretrained(source, local_files_only=True)
                model = model_cls.from_pretrained(source, local_files_only=True, dtype=dtype)
            except OSError:
                offline = hub_unreachable()
                if offline:
                    raise InputError(
                        f"checkpoint {source!r}: the weights are not in the local cache and cannot be downloaded "
                        f"({offline}); download them first, e.g. `huggingface-cli download {source}`, "
                        f"or set checkpoint to a local folder"
                    ) from None
                processor = processor_cls.from_pretrained(source)
                model = model_cls.from_pretrained(source, dtype=dtype)
    except InputError:
        raise
    except Exception as exc:  # transformers raises OSError, ValueError, EnvironmentError, safetensors errors
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if local:
            raise InputError(
                f"checkpoint folder {source} could not be read ({type(exc).__name__}: {reason}); "
                f"it should contain {REQUIRED_CONTENTS}"
            ) from None
        raise InputError(
            f"checkpoint {source!r}: the weights are not in the local cache and could not be downloaded "
            f"({type(exc).__name__}); download them first, e.g. `huggingface-cli download {source}`, "
            f"or set checkpoint to a local folder"
        ) from None
    model.eval()
    return model, processor


def resize_depth(depth, size: tuple[int, int], mode: str = "bicubic"):
    """Resize an (H, W) torch depth map to ``size`` = (height, width) with torch only.

    Invalid values (NaN, inf, <= 0) never blend into valid ones: they are filled before the
    resize and marked NaN again afterwards through a nearest-neighbour resize of the mask.
    """
    torch = import_torch()
    import torch.nn.functional as F

    d = depth.detach().to(torch.float32)
    invalid = ~torch.isfinite(d) | (d <= 0)
    if tuple(d.shape) == tuple(size):
        out = d.clone()
        out[invalid] = float("nan")
        return out
    filled = torch.where(invalid, torch.zeros_like(d), d)
    if invalid.any() and not invalid.all():
        filled = torch.where(invalid, filled[~invalid].median(), filled)
    kwargs = {"align_corners": False} if mode in ("bilinear", "bicubic") else {}
    out = F.interpolate(filled[None, None], size=size, mode=mode, **kwargs)[0, 0]
    bad = F.interpolate(invalid[None, None].to(torch.float32), size=size, mode="nearest")[0, 0] > 0.5
    # Bicubic overshoots at sharp edges; a non-positive result is not a distance.
    out = torch.where(bad | (out <= 0), torch.full_like(out, float("nan")), out)
    return out


class TransformersParams(Params):
    """Parameters shared by the transformers estimators."""

    checkpoint: str = Field(..., min_length=1, description="Hugging Face hub id or a local folder (relative to the config file).")
    device: str = Field("auto", description="'auto' (CUDA when present), 'cpu', 'cuda' or 'cuda:N'.")
    half_precision: bool = Field(False, description="float16 inference (CUDA only; ignored with a warning on the CPU).")
    warmup_runs: int = Field(5, ge=0, description="Inferences run at construction (the original ran 5 before flying).")
    input_camera: Annotated[CameraSpec, AfterValidator(validate_camera_spec)] = Field(
        "kinect", description="Camera the views are rendered in: a named camera (kinect) or a camera dict."
    )
    backend: Literal["torch", "onnxruntime", "openvino"] = Field(
        "torch", description="Where the network runs: torch (eager), onnxruntime or openvino (an export, cached)."
    )
    precision: Literal["fp32", "bf16", "fp16", "int8"] = Field(
        "fp32",
        description="fp32; bf16 (torch, openvino; CPUs with bf16 instructions or CUDA); fp16 (torch on CUDA, "
        "openvino on fp16 CPUs); int8 (onnxruntime only: quantised weights, changes the output).",
    )
    threads: int = Field(0, ge=0, description="Inference threads (0: the backend's default, all cores). torch: process-wide.")
    input_size: Optional[tuple[PositiveInt, PositiveInt]] = Field(
        None, description="(height, width) the network sees, each a multiple of the model's patch rule "
        "(Depth Anything 14, ZoeDepth 32); default: the checkpoint's own resize of the input camera.",
    )
    compile: bool = Field(False, description="torch.compile the model (backend torch only; slow first call).")
    channels_last: bool = Field(False, description="channels-last memory format (backend torch only).")
    cache_dir: Optional[str] = Field(
        None, description="Folder of exported networks (default $MONONAV_CACHE_DIR/depth-export or ~/.cache/mononav/depth-export)."
    )

    @field_validator("device")
    @classmethod
    def _device_shape(cls, value: str) -> str:
        if not re.fullmatch(r"auto|cpu|cuda(:\d+)?|mps", value):
            raise ValueError(f"expected 'auto', 'cpu', 'cuda' or 'cuda:N', got {value!r}")
        return value

    @model_validator(mode="after")
    def _backend_options(self):
        check_backend_precision(self.backend, self.precision)
        if self.backend != "torch" and (self.compile or self.channels_last):
            raise ValueError(f"compile and channels_last apply to backend 'torch' only, not {self.backend!r}")
        if self.half_precision and self.precision not in ("fp32", "fp16"):
            raise ValueError(f"half_precision (fp16) contradicts precision {self.precision!r}; set precision only")
        return self


class TransformersDepthEstimator(DepthEstimator):
    """Base of the transformers estimators: subclasses load their model and predict one image."""

    name: ClassVar[str] = "transformers depth"
    Params: ClassVar[type[TransformersParams]] = TransformersParams

    @classmethod
    def _save_tiny_checkpoint(cls, folder: Path) -> Path:
        """Write a tiny random checkpoint of this model family (combination tests)."""
        raise TypeError(f"{cls.__name__} has no tiny test checkpoint")

    @classmethod
    def combination_test_params(cls):
        # Real weights cannot be fetched in tests: the whole inference path runs on a tiny,
        # randomly initialised checkpoint of the same architecture, loaded from a folder.
        import tempfile

        folder = Path(tempfile.gettempdir()) / f"mononav-tiny-{cls.name}"
        if not (folder / "config.json").exists():
            staging = Path(tempfile.mkdtemp(prefix=f"mononav-tiny-{cls.name}-"))
            cls._save_tiny_checkpoint(staging)
            try:  # atomic publish: parallel test workers may race here
                os.rename(staging, folder)
            except OSError:
                import shutil

                shutil.rmtree(staging, ignore_errors=True)
        return {"checkpoint": str(folder), "warmup_runs": 0, "input_camera": "kinect-320x240"}

    def __init__(self, params: Optional[TransformersParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        self._camera = resolve_input_camera(self.params.input_camera)
        self.torch = import_torch()
        self.device = select_device(self.params.device)
        p = self.params
        precision = "fp16" if p.half_precision and self.device.type == "cuda" else p.precision
        self.precision = precision
        # fp16 weights only where they run (CUDA); make_runner refuses fp16 torch on the CPU
        self.dtype = self.torch.float16 if precision == "fp16" and self.device.type == "cuda" else select_dtype(p.half_precision, self.device)
        self.model, self.processor = self._load()
        self.model.to(self.device)
        if p.input_size is not None:
            self._apply_input_size(p.input_size)
        self.input_shape = self._network_input_shape()
        cache_dir = Path(self.context.resolve_path(p.cache_dir)) if p.cache_dir else default_cache_dir()
        source, _ = resolve_checkpoint(p.checkpoint, self.context)
        self.net, self.export_path, self.exported_now = make_runner(
            model=self.model, backend=p.backend, precision=precision, device=self.device,
            input_shape=self.input_shape, threads=p.threads, compile_model=p.compile,
            channels_last=p.channels_last, cache_dir=cache_dir, checkpoint=source, label=self.name,
        )
        self.warmup_s = self._warm_up(p.warmup_runs)

    # -- subclass API ---------------------------------------------------------------------------
    @abc.abstractmethod
    def _load(self):
        """(model, image processor) loaded from ``self.params.checkpoint``."""

    @abc.abstractmethod
    def _predict(self, image: np.ndarray):
        """Metric depth (H, W) torch tensor at the view resolution for one HxWx3 uint8 image."""

    # -- shared ---------------------------------------------------------------------------------
    @property
    def input_camera(self) -> PinholeCamera:
        return self._camera

    def _pixel_values(self, image: np.ndarray):
        batch = self.processor(images=image, return_tensors="pt")
        return batch["pixel_values"].to(self.device, self.dtype)

    def _apply_input_size(self, size: tuple[int, int]) -> None:
        """Make the image processor resize to exactly ``size`` (height, width), checking the patch rule."""
        multiple = int(getattr(self.processor, "ensure_multiple_of", 1) or 1)
        h, w = size
        if h % multiple or w % multiple:
            near = lambda v: max(multiple, round(v / multiple) * multiple)  # noqa: E731
            raise InputError(
                f"{self.name}: input_size {h}x{w} breaks the model's multiple-of-{multiple} rule; "
                f"e.g. input_size: [{near(h)}, {near(w)}]"
            )
        self.processor.size = {"height": h, "width": w}
        self.processor.keep_aspect_ratio = False

    def _network_input_shape(self) -> tuple[int, int, int, int]:
        """The (1, 3, H, W) the processor makes of a view in the input camera (fixed per run)."""
        cam = self._camera
        return tuple(self._pixel_values(np.zeros((cam.height, cam.width, 3), dtype=np.uint8)).shape)

    def _warm_up(self, runs: int) -> float:
        """First inferences are slow (allocations, kernel selection): run them before flying."""
        if runs == 0:
            return 0.0
        cam = self._camera
        rng = np.random.default_rng(0)
        image = rng.integers(0, 256, size=(cam.height, cam.width, 3), dtype=np.uint8)
        t0 = time.perf_counter()
        for _ in range(runs):
            self._predict(image)
        return time.perf_counter() - t0

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        image = check_view_image(view, self.name)
        depth = self._predict(image)
        out = depth.detach().to("cpu", self.torch.float32).numpy()
        out = np.ascontiguousarray(out, dtype=np.float32)
        out[~(np.isfinite(out) & (out > 0))] = np.nan
        return DepthImage(out, view.camera)

    def close(self) -> None:
        model = getattr(self, "model", None)
        if model is not None and getattr(self, "device", None) is not None and self.device.type == "cuda":
            self.torch.cuda.empty_cache()
