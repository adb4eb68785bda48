"""Plumbing shared by the transformers-based depth estimators (ZoeDepth, Depth Anything).

Device and dtype choice, checkpoint resolution and loading with one-line errors, warm-up,
and the depth resize done with ``torch.nn.functional.interpolate`` (transformers' own
post-processing resizes with torchvision, which this project does not install).

Where the network runs (torch, ONNX Runtime, OpenVINO; precision, threads, input size) is
``inference_backends``; the estimators call ``self.net(pixel_values)`` whatever the backend.
With a runtime backend the torch model is never built in this process: ``load_pretrained``
returns a ``DeferredModel`` (the config, the folder, the model class) beside the image
processor, the weights are identified by the sha256 of their files, and the network is loaded
only by the export child, once per cache entry.

Imported only when a config selects one of these estimators: it imports torch.
"""

from __future__ import annotations

import abc
import contextvars
import json
import os
import re
import socket
import time
import warnings
from pathlib import Path
from typing import Annotated, ClassVar, Generic, Literal, Optional, Sequence, TypeVar
from urllib.parse import urlparse

import numpy as np
from pydantic import AfterValidator, Field, PositiveInt, field_validator, model_validator

from mononav_core.camera import PinholeCamera
from mononav_core.errors import InputError
from mononav_core.interfaces import Context, DepthEstimator, Params
from mononav_core.types import DepthImage, View

from .export_cache import default_cache_dir, file_fingerprint
from .inference_backends import (ExportSource, check_backend_precision, make_runner, resolve_backend,
                                 resolve_precision)
from .common import CameraSpec, check_view_image, resolve_input_camera, validate_camera_spec

# Files a local checkpoint folder must hold (transformers' save_pretrained layout).
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin", "pytorch_model.bin.index.json")
REQUIRED_CONTENTS = "config.json, model weights (model.safetensors or pytorch_model.bin) and preprocessor_config.json"
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")
# Set by the estimator around ``_load()`` when a runtime backend will run the network: the
# subclasses' ``load_pretrained`` call then returns a DeferredModel instead of the torch model.
_DEFER_MODEL: contextvars.ContextVar[bool] = contextvars.ContextVar("mononav_defer_model", default=False)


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


class DeferredModel:
    """Stands for a transformers model that this process does not build: its config (read from
    config.json), the local folder holding it and the class that would load it."""

    def __init__(self, model_cls, folder: Path, config):
        self.model_class = f"{model_cls.__module__}:{model_cls.__qualname__}"
        self.folder = Path(folder)
        self.config = config

    def eval(self):
        return self

    def weight_files(self) -> list[Path]:
        """config.json and the weight files (every shard an index names), in a fixed order."""
        files = [self.folder / "config.json"]
        for name in WEIGHT_FILES:
            path = self.folder / name
            if path.is_file():
                files.append(path)
                if name.endswith(".index.json"):
                    shards = sorted(set(json.loads(path.read_text()).get("weight_map", {}).values()))
                    files.extend(self.folder / shard for shard in shards)
                break
        return files

    def export_source(self, memo_dir: Optional[Path] = None) -> ExportSource:
        return ExportSource(
            model_id=str(self.folder), loader="mononav_depth.inference_backends:load_transformers_depth",
            args={"model_class": self.model_class, "folder": str(self.folder)},
            fingerprint=file_fingerprint(self.weight_files(), memo_dir), input_kind="processor",
        )


def _check_weights_readable(folder: Path) -> None:
    """Parse the safetensors headers (cheap: no tensor is read) so a broken file is one line here,
    not a failure deep in the export child."""
    files = sorted(folder.glob("*.safetensors"))
    if not files:
        return
    from safetensors import safe_open

    for path in files:
        with safe_open(str(path), framework="numpy") as f:
            f.keys()


def _snapshot_folder(repo_id: str) -> Path:
    """The local folder of a hub checkpoint: the cached snapshot, downloaded first if the hub is
    reachable; InputError otherwise."""
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(repo_id, local_files_only=True))
    except Exception:
        offline = hub_unreachable()
        if offline:
            raise InputError(
                f"checkpoint {repo_id!r}: the weights are not in the local cache and cannot be downloaded "
                f"({offline}); download them first, e.g. `huggingface-cli download {repo_id}`, "
                f"or set checkpoint to a local folder"
            ) from None
    try:
        return Path(snapshot_download(repo_id))
    except Exception as exc:
        raise InputError(
            f"checkpoint {repo_id!r}: the weights are not in the local cache and could not be downloaded "
            f"({type(exc).__name__}); download them first, e.g. `huggingface-cli download {repo_id}`, "
            f"or set checkpoint to a local folder"
        ) from None


def _load_deferred(model_cls, processor_cls, source: str, local: bool):
    folder = Path(source) if local else _snapshot_folder(source)
    if not local:
        check_checkpoint_folder(folder)
    try:
        processor = processor_cls.from_pretrained(str(folder), local_files_only=True)
        config_cls = getattr(model_cls, "config_class", None)
        if config_cls is None:  # the Auto* classes: the config names its own class
            from transformers import AutoConfig as config_cls
        config = config_cls.from_pretrained(str(folder), local_files_only=True)
        _check_weights_readable(folder)
    except InputError:
        raise
    except Exception as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(
            f"checkpoint folder {folder} could not be read ({type(exc).__name__}: {reason}); "
            f"it should contain {REQUIRED_CONTENTS}"
        ) from None
    return DeferredModel(model_cls, folder, config), processor


def load_pretrained(model_cls, processor_cls, spec: str, context: Context, dtype):
    """Load model and image processor from a folder or a hub id; InputError (one line) on failure.

    Inside an estimator that runs a runtime backend (``_DEFER_MODEL``) the model is a
    ``DeferredModel``: its config and files, not its weights."""
    source, local = resolve_checkpoint(spec, context)
    if local:
        check_checkpoint_folder(Path(source))
    if _DEFER_MODEL.get():
        return _load_deferred(model_cls, processor_cls, source, local)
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
    backend: Literal["auto", "torch", "onnxruntime", "openvino"] = Field(
        "auto", description="Where the network runs: auto (openvino on the CPU when installed, else onnxruntime, "
        "else torch; torch on CUDA), torch (eager), onnxruntime or openvino (an export, cached).",
    )
    precision: Literal["fp32", "bf16", "fp16", "int8", "auto"] = Field(
        "fp32",
        description="fp32; bf16 (torch, openvino; CPUs with bf16 instructions or CUDA); fp16 (torch on CUDA, "
        "openvino on fp16 CPUs); int8 (onnxruntime, openvino: post-training quantised, changes the output); "
        "auto (bf16 where openvino runs it on this CPU, else fp32).",
    )
    int8_mode: Literal["static", "dynamic"] = Field(
        "static", description="precision int8: static (weights and activations, calibrated on synthetic hallway "
        "views) or dynamic (weights only; onnxruntime only).",
    )
    export_memory_mb: Optional[int] = Field(
        None, ge=0, description="Address-space limit of the export child in MB (default $MONONAV_EXPORT_MEMORY_MB, "
        "else 80% of physical memory; 0: no limit).",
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
        if self.precision == "int8" and self.int8_mode == "dynamic" and self.backend == "openvino":
            raise ValueError("int8_mode 'dynamic' is onnxruntime's (weights only); with openvino use int8_mode: static")
        if self.backend not in ("torch", "auto") and (self.compile or self.channels_last):
            raise ValueError(f"compile and channels_last apply to backend 'torch' only, not {self.backend!r}")
        if self.half_precision and self.precision not in ("fp32", "fp16"):
            raise ValueError(f"half_precision (fp16) contradicts precision {self.precision!r}; set precision only")
        return self


TP = TypeVar("TP", bound=TransformersParams)  # a transformers estimator's params: TransformersParams or a subclass


class TransformersDepthEstimator(DepthEstimator[TP], Generic[TP]):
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

    def __init__(self, params: Optional[TP] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        self._camera = resolve_input_camera(self.params.input_camera)
        self.torch = import_torch()
        self.device = select_device(self.params.device)
        p = self.params
        precision = "fp16" if p.half_precision and self.device.type == "cuda" else p.precision
        backend = p.backend
        if backend == "auto" and (p.compile or p.channels_last):
            backend = "torch"  # torch-only options
        elif backend == "auto" and precision == "int8" and p.int8_mode == "dynamic":
            backend = "onnxruntime"  # dynamic quantisation is onnxruntime's
        self.backend = resolve_backend(backend, self.device.type, precision)
        precision = resolve_precision(self.backend, precision, self.device.type)
        self.precision = precision
        # fp16 weights only where they run (CUDA); make_runner refuses fp16 torch on the CPU
        self.dtype = self.torch.float16 if precision == "fp16" and self.device.type == "cuda" else select_dtype(p.half_precision, self.device)
        deferred = self.backend != "torch"
        token = _DEFER_MODEL.set(deferred)
        try:
            self.model, self.processor = self._load()
        finally:
            _DEFER_MODEL.reset(token)
        self.model_config = self.model.config
        if not deferred:
            self.model.to(self.device)
        if p.input_size is not None:
            self._apply_input_size(p.input_size)
        self.input_shape = self._network_input_shape()
        cache_dir = Path(self.context.resolve_path(p.cache_dir)) if p.cache_dir else default_cache_dir()
        source = self.model.export_source(cache_dir) if deferred else None
        self.net, self.export_path, self.exported_now = make_runner(
            model=None if deferred else self.model, source=source, backend=self.backend, precision=precision,
            device=self.device, input_shape=self.input_shape, threads=p.threads, compile_model=p.compile,
            channels_last=p.channels_last, cache_dir=cache_dir, label=self.name, int8_mode=p.int8_mode,
            calibration=self._calibration_inputs, memory_limit_mb=p.export_memory_mb,
        )
        if deferred:
            self.model = None  # nothing of the torch network lives in this process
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

    def _calibration_inputs(self):
        """Static int8 calibration: synthetic hallway views in the input camera through this
        estimator's own pre-processing (and their mirror images, as the flip pass sees them)."""
        from mononav_core.testing.depth import make_view

        from .inference_backends import CALIBRATION_VIEWS

        cam = self._camera
        out = []
        for s in range(CALIBRATION_VIEWS // 2):
            x = self._pixel_values(make_view(cam, seed=s, frame_index=s).image).to("cpu", self.torch.float32).numpy()[0]
            out += [x, x[:, :, ::-1]]
        return np.stack(out)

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
