"""Where a depth network runs: torch (eager or compiled), ONNX Runtime or OpenVINO.

Every runner is a callable ``pixel_values (1, 3, H, W) float32 -> predicted depth (1, H', W')
float32``; it takes a torch tensor or a numpy array and answers in kind, so the estimators'
pre- and post-processing is the same on every backend.

ONNX Runtime and OpenVINO run an export of the network at one fixed input size (static shapes
let both runtimes plan their kernels once), made the way both projects document it:

- **exported once, in a child process** (``export_cache.run_in_child``, address space bounded
  by ``export_memory_limit_mb``), from an ``ExportSource`` (how to load the torch network from
  its files), into the cache (``export_cache``) keyed by model id, a sha256 of the weight
  files, input size, backend and its version, and file precision;
- **loaded without the torch model**: on a warm start this process reads the compiled model
  from the cache and never builds the torch network (torch the library may still be imported by
  an estimator's pre-processing); on a cold start the torch network lives only in the child;
- OpenVINO gets its own IR (``model.xml``/``.bin``, converted in the child by
  ``openvino.convert_model`` and saved uncompressed, fp32 weights), so a start reads IR instead
  of converting ONNX; ONNX Runtime gets the ONNX file (opset 17).

Precisions: fp32 everywhere; bf16 (torch autocast, OpenVINO's inference precision) where the
CPU has bf16 instructions (detected: OpenVINO's ``OPTIMIZATION_CAPABILITIES``, oneDNN's check
for torch; ``cpu_bf16_report`` prints the cpuinfo flags beside them) or on CUDA; fp16 on CUDA
(torch) or a CPU with fp16 instructions (OpenVINO); int8 (ONNX Runtime or OpenVINO) only on
request, because it changes the output: post-training quantisation with onnxruntime's
quantizer, ``static`` (QDQ, activations calibrated on synthetic hallway views through the
estimator's own pre-processing; what ONNX Runtime recommends for CNNs) or ``dynamic`` (weights
only; its recommendation for transformers). OpenVINO runs the QDQ model with its int8 kernels.
``auto`` picks OpenVINO on the CPU when installed (else ONNX Runtime, else torch) and torch on
CUDA; precision ``auto`` is bf16 where the chosen backend can run it on this CPU, else fp32.
"""

from __future__ import annotations

import gc
import importlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

from mononav_core.errors import InputError

BACKENDS = ("torch", "onnxruntime", "openvino")
PRECISIONS = ("fp32", "bf16", "fp16", "int8")
# What each backend can run at all; whether this machine's CPU/GPU can is checked at load.
SUPPORTED = {
    "torch": ("fp32", "bf16", "fp16"),
    "onnxruntime": ("fp32", "int8"),
    "openvino": ("fp32", "bf16", "fp16", "int8"),
}
INT8_MODES = ("static", "dynamic")
ONNX_OPSET = 17
# Bumped when what an entry holds changes (2: OpenVINO IR instead of ONNX, static int8), so
# older entries read as stale and are rebuilt.
EXPORT_FORMAT = 2
CALIBRATION_VIEWS = 16
_PIP = {"onnxruntime": "onnxruntime", "openvino": "openvino"}


def check_backend_precision(backend: str, precision: str) -> None:
    """ValueError (the config turns it into one line at the key) for a pair no backend offers."""
    if backend == "auto" or precision == "auto":
        return
    if precision not in SUPPORTED[backend]:
        offered = [b for b in BACKENDS if precision in SUPPORTED[b]]
        raise ValueError(
            f"precision {precision!r} is not supported by backend {backend!r} (it supports "
            f"{', '.join(SUPPORTED[backend])}); {precision} is offered by {', '.join(offered)}"
        )


def installed(backend: str) -> bool:
    try:
        importlib.import_module(backend)
    except ImportError:
        return False
    return True


def resolve_backend(backend: str, device_type: str = "cpu", precision: str = "fp32") -> str:
    """What ``auto`` stands for: on the CPU OpenVINO when installed (the fastest measured here
    for the ViT models, docs/perception.md), else ONNX Runtime, else torch; torch on CUDA
    (OpenVINO does not drive NVIDIA GPUs). A precision the runtime lacks skips it."""
    if backend != "auto":
        return backend
    if device_type == "cpu":
        for name in ("openvino", "onnxruntime"):
            if (precision == "auto" or precision in SUPPORTED[name]) and installed(name):
                return name
    return "torch"


def import_backend(backend: str):
    try:
        if backend == "onnxruntime":
            import onnxruntime as module
        else:
            import openvino as module
    except ImportError:
        raise InputError(
            f"backend {backend!r} needs the {_PIP[backend]} package: pip install 'mononav-depth[learned]' "
            f"(or pip install {_PIP[backend]})"
        ) from None
    return module


def backend_version(backend: str) -> str:
    if backend == "torch":
        import torch

        return torch.__version__
    return str(import_backend(backend).__version__)


def _transformers_version() -> str:
    """Part of an export's identity; 'none' for networks that are not transformers models."""
    try:
        import transformers
    except ImportError:
        return "none"
    return str(transformers.__version__)


def _torch_version() -> str:
    """The exporter's version, read without importing torch (this process may never need it)."""
    try:
        from importlib.metadata import version

        return version("torch")
    except Exception:  # not installed: the child's export would fail and say so
        return "none"


# -- bf16 detection --------------------------------------------------------------------------------
def cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_has_bf16() -> bool:
    """Whether torch's oneDNN runs bf16 on this CPU (torch's own check)."""
    import torch

    try:
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def openvino_capabilities() -> set[str]:
    try:
        import openvino
    except ImportError:
        return set()
    return set(openvino.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES"))


def bf16_available(backend: str) -> bool:
    """Whether ``backend`` can run bf16 on this CPU: asked of the runtime itself, never assumed."""
    if backend == "openvino":
        return "BF16" in openvino_capabilities()
    if backend == "torch":
        return cpu_has_bf16()
    return False


def cpu_bf16_report() -> str:
    """One line: the CPU's bf16-related flags and what each runtime says it can do."""
    flags = cpu_flags()
    wanted = ("avx512f", "avx512_bf16", "amx_bf16", "amx_tile", "avx512_fp16", "avx_vnni", "avx512_vnni")
    parts = [f"{f}: {'yes' if f in flags else 'no'}" for f in wanted]
    caps = openvino_capabilities()
    if caps:
        parts.append(f"openvino CPU: {'/'.join(sorted(caps))}")
    try:
        parts.append(f"torch oneDNN bf16: {'yes' if cpu_has_bf16() else 'no'}")
    except ImportError:
        pass
    return ", ".join(parts)


def resolve_precision(backend: str, precision: str, device_type: str = "cpu") -> str:
    """``auto``: bf16 where ``backend`` runs it on this CPU (OpenVINO only: the runtime that
    defaults to it itself), else fp32. Anything else is returned as it is."""
    if precision != "auto":
        return precision
    if backend == "openvino" and device_type == "cpu" and bf16_available("openvino"):
        return "bf16"
    return "fp32"


# -- what to export, and the export itself (run in the child) ------------------------------------
@dataclass(frozen=True)
class ExportSource:
    """How to build the torch network from files, in this process or an export child.

    ``loader`` ("module:function") called with ``args`` (JSON-able) returns a torch module whose
    ``forward(pixel_values)`` is the predicted depth tensor (1, H', W'). ``model_id`` (a folder
    or hub id) and ``fingerprint`` (sha256 of the weight files) are part of the cache key.
    ``input_kind`` says how calibration inputs for static int8 are made: ``unit-rgb`` (the image
    in [0, 1], channels first) or ``processor`` (the estimator passes its own)."""

    model_id: str
    loader: str
    args: dict = field(default_factory=dict)
    fingerprint: str = ""
    input_kind: str = "processor"

    def load(self):
        module, _, func = self.loader.partition(":")
        return getattr(importlib.import_module(module), func)(**self.args)


def _import_attr(spec: str):
    module, _, name = spec.partition(":")
    obj = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def depth_only(model):
    """A transformers depth model as ``pixel_values -> predicted_depth`` (what export traces)."""
    import torch

    class DepthOnly(torch.nn.Module):
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, pixel_values):
            return self.inner(pixel_values=pixel_values).predicted_depth

    return DepthOnly(model).eval()


def load_transformers_depth(model_class: str, folder: str):
    """ExportSource loader: a transformers checkpoint folder, fp32, as ``depth_only``."""
    import torch

    cls = _import_attr(model_class)
    model = cls.from_pretrained(folder, local_files_only=True, dtype=torch.float32).eval()
    return depth_only(model)


def load_compact_depth(folder: str):
    """ExportSource loader: a compact model folder (its forward already gives (B, H, W) depth)."""
    from .compact.artifact import read_model_folder

    return read_model_folder(folder).load_network()


def compact_export_source(model_folder) -> ExportSource:
    """The ExportSource of a compact ``ModelFolder`` (weights identified by its checked sha256)."""
    return ExportSource(
        model_id=str(model_folder.folder), loader="mononav_depth.inference_backends:load_compact_depth",
        args={"folder": str(model_folder.folder)}, fingerprint=str(model_folder.weights_sha256), input_kind="unit-rgb",
    )


def export_onnx(model, input_shape: tuple[int, int, int, int], path: Path) -> None:
    """Trace ``model`` (``forward(pixel_values) -> depth``) at one input shape into an ONNX file
    (the TorchScript exporter: it needs no onnxscript, and these graphs are static anyway)."""
    import warnings

    import torch

    sample = torch.zeros(input_shape, dtype=torch.float32)
    # The tracer warns about every shape-dependent branch; the shape is fixed by design here.
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model, (sample,), str(path), dynamo=False, opset_version=ONNX_OPSET,
            input_names=["pixel_values"], output_names=["predicted_depth"],
        )


def quantize_int8(fp32_path: Path, out_path: Path, mode: str, calibration_path: Optional[Path]) -> None:
    """onnxruntime post-training quantisation: ``static`` = QDQ, per-channel int8 weights and
    uint8 activations whose ranges are the min/max over the calibration inputs; ``dynamic`` =
    int8 weights, activation ranges computed per call."""
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType,
                                          quantize_dynamic, quantize_static)

    if mode == "dynamic":
        quantize_dynamic(str(fp32_path), str(out_path), weight_type=QuantType.QInt8)
        return
    import numpy as np

    batches = np.load(calibration_path)

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.i = 0

        def get_next(self):
            if self.i >= len(batches):
                return None
            self.i += 1
            return {"pixel_values": np.ascontiguousarray(batches[self.i - 1 : self.i], dtype=np.float32)}

    quantize_static(
        str(fp32_path), str(out_path), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
        weight_type=QuantType.QInt8, activation_type=QuantType.QUInt8, calibrate_method=CalibrationMethod.MinMax,
    )


def build_export(folder: str, source: dict, backend: str, input_shape: list, precision: str,
                 int8_mode: str = "static", calibration: Optional[str] = None) -> dict:
    """Write one cache entry's model file into ``folder`` (runs in the export child).

    The torch network is loaded here, exported to ONNX and dropped before quantisation and
    OpenVINO's conversion, so the child's peak is the larger of the steps, not their sum."""
    import torch

    folder = Path(folder)
    model = ExportSource(**source).load()
    fp32 = folder / ("model.onnx" if backend == "onnxruntime" and precision != "int8" else "fp32.onnx")
    torch.set_num_threads(max(1, torch.get_num_threads()))
    export_onnx(model, tuple(input_shape), fp32)
    del model
    gc.collect()
    onnx_path = fp32
    if precision == "int8":
        onnx_path = folder / ("model.onnx" if backend == "onnxruntime" else "int8.onnx")
        quantize_int8(fp32, onnx_path, int8_mode, Path(calibration) if calibration else None)
        fp32.unlink()
    info = {"onnx_mb": round(onnx_path.stat().st_size / 2**20, 2)}
    if backend == "openvino":
        import openvino as ov

        ov_model = ov.convert_model(str(onnx_path))
        # compress_to_fp16 defaults to True: fp32 weights must stay fp32 (bf16 is a runtime hint)
        ov.save_model(ov_model, str(folder / "model.xml"), compress_to_fp16=False)
        onnx_path.unlink()
    return info


# -- runners ---------------------------------------------------------------------------------------
class TorchRunner:
    """Eager (or ``torch.compile``d) torch under inference mode; bf16 through autocast."""

    def __init__(self, model, device, precision: str, compile_model: bool = False, channels_last: bool = False):
        import torch

        self.torch = torch
        self.model = model
        self.device = device
        self.precision = precision
        if channels_last:
            model.to(memory_format=torch.channels_last)
        self.channels_last = channels_last
        self._forward = torch.compile(model, dynamic=False) if compile_model else None

    def __call__(self, pixel_values):
        torch = self.torch
        as_numpy = not isinstance(pixel_values, torch.Tensor)
        if as_numpy:
            pixel_values = torch.from_numpy(pixel_values)
        if self.channels_last:
            pixel_values = pixel_values.contiguous(memory_format=torch.channels_last)
        model = self._forward if self._forward is not None else self.model
        with torch.inference_mode():
            if self.precision == "bf16":
                with torch.autocast(device_type=self.device.type, dtype=torch.bfloat16):
                    out = model(pixel_values=pixel_values).predicted_depth
            else:
                out = model(pixel_values=pixel_values).predicted_depth
        out = out.to(torch.float32)
        return out.cpu().numpy() if as_numpy else out


def _to_numpy(pixel_values, expected):
    """(contiguous float32 numpy input, whether the caller gave a torch tensor)."""
    import numpy as np

    is_torch = type(pixel_values).__module__.startswith("torch")
    if tuple(pixel_values.shape) != tuple(expected):
        raise InputError(
            f"the exported depth network takes input {expected[2]}x{expected[3]} but got "
            f"{pixel_values.shape[2]}x{pixel_values.shape[3]}; the export is made for one input size"
        )
    if is_torch:
        pixel_values = pixel_values.detach().to("cpu").numpy()
    return np.ascontiguousarray(pixel_values, dtype=np.float32), is_torch


def _answer(out, is_torch: bool):
    if is_torch:
        import torch

        return torch.from_numpy(out)
    return out


class OnnxRuntimeRunner:
    def __init__(self, session, input_shape):
        self.session = session
        self.input_shape = tuple(input_shape)

    def __call__(self, pixel_values):
        x, is_torch = _to_numpy(pixel_values, self.input_shape)
        return _answer(self.session.run(None, {"pixel_values": x})[0], is_torch)


class OpenVINORunner:
    def __init__(self, compiled, input_shape):
        self.compiled = compiled
        self.request = compiled.create_infer_request()
        self.output = compiled.output(0)
        self.input_shape = tuple(input_shape)

    def __call__(self, pixel_values):
        import numpy as np

        x, is_torch = _to_numpy(pixel_values, self.input_shape)
        out = self.request.infer({0: x}, share_inputs=True)
        # copy: the request reuses its output buffer on the next call
        return _answer(np.array(out[self.output], dtype=np.float32, copy=True), is_torch)


def _check_shape(pixel_values, expected) -> None:
    _to_numpy(pixel_values, expected)


def unit_rgb_calibration(input_shape: Sequence[int], count: int = CALIBRATION_VIEWS):
    """Calibration inputs for networks that take the image in [0, 1] (the compact network):
    synthetic hallway views (``mononav_core.testing.depth.make_view``) at the input size."""
    import numpy as np

    from mononav_core.camera import KINECT
    from mononav_core.testing.depth import make_view

    h, w = int(input_shape[2]), int(input_shape[3])
    cam = KINECT.scaled(w, h)
    out = [make_view(cam, seed=s, frame_index=s).image.transpose(2, 0, 1).astype(np.float32) / 255.0 for s in range(count)]
    return np.stack(out)


def make_runner(
    *,
    backend: str,
    precision: str,
    device,
    input_shape: tuple[int, int, int, int],
    threads: int,
    cache_dir: Path,
    label: str,
    source: Optional[ExportSource] = None,
    model=None,
    compile_model: bool = False,
    channels_last: bool = False,
    int8_mode: str = "static",
    calibration: Optional[Callable[[], object]] = None,
    memory_limit_mb: Optional[int] = None,
    checkpoint: Optional[str] = None,
    fingerprint: Optional[Callable[[], str]] = None,
):
    """(runner, export path or None, whether an export was built now).

    ``torch`` runs ``model`` (a loaded module answering ``model(pixel_values=x).predicted_depth``,
    or built from ``source``); the runtimes need ``source`` and never hold the torch network here.
    ``calibration()`` gives the static-int8 calibration inputs (N, 3, H, W) float32 (default for
    ``unit-rgb`` sources: synthetic hallway views). ``checkpoint``/``fingerprint`` are the old
    spelling of ``source.model_id``/``source.fingerprint``.
    """
    backend = resolve_backend(backend, getattr(device, "type", "cpu"), precision)
    precision = resolve_precision(backend, precision, getattr(device, "type", "cpu"))
    try:
        check_backend_precision(backend, precision)
    except ValueError as exc:  # e.g. half_precision on CUDA with an fp32-only backend
        raise InputError(str(exc)) from None
    if int8_mode not in INT8_MODES:
        raise InputError(f"int8_mode {int8_mode!r}: expected one of {', '.join(INT8_MODES)}")
    if backend == "torch":
        import torch

        if precision == "bf16" and device.type == "cpu" and not cpu_has_bf16():
            raise InputError(f"precision 'bf16': this CPU has no bf16 instructions ({cpu_bf16_report()}); use precision: fp32")
        if precision == "fp16" and device.type != "cuda":
            raise InputError("precision 'fp16' with backend 'torch' needs CUDA (device: cuda); on the CPU use fp32 or bf16")
        if threads:
            torch.set_num_threads(threads)  # process-wide: torch has no per-model thread pool
        if model is None:
            if source is None:
                raise TypeError("make_runner: backend 'torch' needs model or source")
            model = _predicted_depth_module(source.load())
        return TorchRunner(model, device, precision, compile_model, channels_last), None, False

    if source is None:
        raise TypeError(f"make_runner: backend {backend!r} needs an ExportSource (the export runs in a child process)")
    from .export_cache import cached_build, default_memory_limit_mb, run_in_child

    module = import_backend(backend)
    file_precision = {"int8": f"int8-{int8_mode}"}.get(precision, "fp32")
    name_fields = {
        "checkpoint": checkpoint or source.model_id, "family": label, "input_shape": "x".join(map(str, input_shape)),
        "backend": backend, "file_precision": file_precision,
    }
    built_from = {
        "weights": fingerprint() if fingerprint else source.fingerprint,
        "torch": _torch_version(), "transformers": _transformers_version(),
        "backend_version": module.__version__, "opset": ONNX_OPSET, "export_format": EXPORT_FORMAT,
    }
    limit = default_memory_limit_mb() if memory_limit_mb is None else int(memory_limit_mb)

    def build(folder: Path) -> dict:
        calibration_path = None
        if precision == "int8" and int8_mode == "static":
            import numpy as np

            if calibration is not None:
                inputs = calibration()
            elif source.input_kind == "unit-rgb":
                inputs = unit_rgb_calibration(input_shape)
            else:
                raise InputError(f"{label}: static int8 needs calibration inputs; use int8_mode: dynamic")
            calibration_path = folder / "calibration.npy"
            np.save(calibration_path, np.ascontiguousarray(inputs, dtype=np.float32))
        info = run_in_child(
            "mononav_depth.inference_backends:build_export",
            {"folder": str(folder), "source": asdict(source), "backend": backend, "input_shape": list(input_shape),
             "precision": precision, "int8_mode": int8_mode,
             "calibration": str(calibration_path) if calibration_path else None},
            limit, f"depth export of {label} ({source.model_id}) for {backend} {file_precision}",
        )
        if calibration_path is not None:
            info["calibration_views"] = int(np.load(calibration_path, mmap_mode="r").shape[0])
            calibration_path.unlink()
        return info

    if backend == "onnxruntime":
        providers = ["CPUExecutionProvider"]
        if device.type == "cuda":
            if "CUDAExecutionProvider" not in module.get_available_providers():
                raise InputError("backend 'onnxruntime' with device cuda needs onnxruntime-gpu (pip install onnxruntime-gpu); or use device: cpu")
            providers = ["CUDAExecutionProvider", "CPUExecutionProvider"]

        def load(path: Path):
            options = module.SessionOptions()
            options.intra_op_num_threads = threads
            options.inter_op_num_threads = 1
            options.graph_optimization_level = module.GraphOptimizationLevel.ORT_ENABLE_ALL
            return module.InferenceSession(str(path), sess_options=options, providers=providers)

        session, path, built = cached_build(cache_dir, name_fields, built_from, "model.onnx", build, load, label)
        return OnnxRuntimeRunner(session, input_shape), path, built

    # openvino
    if device.type == "cuda":
        raise InputError("backend 'openvino' runs on the CPU here (its GPU plugin is for Intel GPUs); use device: cpu, or backend torch/onnxruntime for CUDA")
    core = module.Core()
    capabilities = set(core.get_property("CPU", "OPTIMIZATION_CAPABILITIES"))
    if precision == "fp16" and "FP16" not in capabilities:
        raise InputError(f"precision 'fp16' with backend 'openvino': this CPU has no fp16 instructions (openvino CPU: {'/'.join(sorted(capabilities))}); use fp32 (or bf16 where supported)")
    if precision == "bf16" and "BF16" not in capabilities:
        raise InputError(f"precision 'bf16' with backend 'openvino': this CPU has no bf16 instructions ({cpu_bf16_report()}); use fp32")
    # OpenVINO silently runs bf16 on CPUs that have it unless told otherwise: fp32 must be asked for.
    # An int8 model keeps its non-quantised ops in fp32.
    hint = {"fp32": "f32", "bf16": "bf16", "fp16": "f16", "int8": "f32"}[precision]
    config = {"INFERENCE_PRECISION_HINT": hint, "PERFORMANCE_HINT": "LATENCY"}
    if threads:
        config["INFERENCE_NUM_THREADS"] = threads

    def load_ir(path: Path):
        # Not OpenVINO's CACHE_DIR blob cache: with openvino 2026.5 a bf16 model reloaded from it
        # gave depths of 1e27 (fp32 then bf16, same folder); reading the saved IR and compiling
        # it skips the ONNX conversion, which is most of a start's cost.
        return core.compile_model(core.read_model(str(path)), "CPU", config)

    compiled, path, built = cached_build(cache_dir, name_fields, built_from, "model.xml", build, load_ir, label)
    return OpenVINORunner(compiled, input_shape), path, built


def _predicted_depth_module(depth_module):
    """A ``forward(pixel_values) -> depth`` module as the torch runner calls it
    (``model(pixel_values=x).predicted_depth``)."""
    import torch

    class Output:
        __slots__ = ("predicted_depth",)

        def __init__(self, depth):
            self.predicted_depth = depth

    class PredictedDepth(torch.nn.Module):
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, pixel_values):
            return Output(self.inner(pixel_values))

    return PredictedDepth(depth_module).eval()
