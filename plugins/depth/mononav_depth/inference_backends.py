"""Where a transformers depth network runs: torch (eager or compiled), ONNX Runtime or OpenVINO.

Every runner is a callable ``pixel_values (1, 3, H, W) float32 torch tensor -> predicted depth
(1, H', W') float32 torch tensor``, so the estimators' pre- and post-processing is the same on
every backend. ONNX Runtime and OpenVINO run an export of the loaded torch model at one fixed
input size (static shapes let both runtimes plan their kernels once), cached by
``export_cache``. Precisions: fp32 everywhere; bf16 (torch autocast, OpenVINO's inference
precision) where the CPU has bf16 instructions or on CUDA; fp16 on CUDA (torch) or a CPU with
fp16 instructions (OpenVINO); int8 (ONNX Runtime dynamic quantisation of the weights) only on
request, because it changes the output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from mononav_core.errors import InputError

BACKENDS = ("torch", "onnxruntime", "openvino")
PRECISIONS = ("fp32", "bf16", "fp16", "int8")
# What each backend can run at all; whether this machine's CPU/GPU can is checked at load.
SUPPORTED = {
    "torch": ("fp32", "bf16", "fp16"),
    "onnxruntime": ("fp32", "int8"),
    "openvino": ("fp32", "bf16", "fp16"),
}
ONNX_OPSET = 17
_PIP = {"onnxruntime": "onnxruntime", "openvino": "openvino"}


def check_backend_precision(backend: str, precision: str) -> None:
    """ValueError (the config turns it into one line at the key) for a pair no backend offers."""
    if precision not in SUPPORTED[backend]:
        offered = [b for b in BACKENDS if precision in SUPPORTED[b]]
        raise ValueError(
            f"precision {precision!r} is not supported by backend {backend!r} (it supports "
            f"{', '.join(SUPPORTED[backend])}); {precision} is offered by {', '.join(offered)}"
        )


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


def cpu_has_bf16() -> bool:
    import torch

    try:
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


class _DepthOnly:
    """Wraps a transformers depth model so export sees ``pixel_values -> predicted_depth``."""

    def __new__(cls, model):
        import torch

        class DepthOnly(torch.nn.Module):
            def __init__(self, inner):
                super().__init__()
                self.inner = inner

            def forward(self, pixel_values):
                return self.inner(pixel_values=pixel_values).predicted_depth

        return DepthOnly(model)


def export_onnx(model, input_shape: tuple[int, int, int, int], path: Path) -> None:
    """Trace ``model`` at one input shape into an ONNX file (the TorchScript exporter: it needs no
    onnxscript, and the traced graph of these ViT+DPT models is static anyway)."""
    import torch

    wrapper = _DepthOnly(model).eval()
    sample = torch.zeros(input_shape, dtype=torch.float32, device=next(model.parameters()).device)
    import warnings

    # The tracer warns about every shape-dependent branch; the shape is fixed by design here.
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            wrapper, (sample,), str(path), dynamo=False, opset_version=ONNX_OPSET,
            input_names=["pixel_values"], output_names=["predicted_depth"],
        )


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
        if self.channels_last:
            pixel_values = pixel_values.contiguous(memory_format=torch.channels_last)
        model = self._forward if self._forward is not None else self.model
        with torch.inference_mode():
            if self.precision == "bf16":
                with torch.autocast(device_type=self.device.type, dtype=torch.bfloat16):
                    out = model(pixel_values=pixel_values).predicted_depth
            else:
                out = model(pixel_values=pixel_values).predicted_depth
        return out.to(torch.float32)


class OnnxRuntimeRunner:
    def __init__(self, session, input_shape):
        self.session = session
        self.input_shape = tuple(input_shape)

    def __call__(self, pixel_values):
        import torch

        _check_shape(pixel_values, self.input_shape)
        x = pixel_values.detach().to("cpu", torch.float32).contiguous().numpy()
        return torch.from_numpy(self.session.run(None, {"pixel_values": x})[0])


class OpenVINORunner:
    def __init__(self, compiled, input_shape):
        self.compiled = compiled
        self.request = compiled.create_infer_request()
        self.input_shape = tuple(input_shape)

    def __call__(self, pixel_values):
        import numpy as np
        import torch

        _check_shape(pixel_values, self.input_shape)
        x = pixel_values.detach().to("cpu", torch.float32).contiguous().numpy()
        out = self.request.infer({0: x})
        # copy: the request reuses its output buffer on the next call
        return torch.from_numpy(np.array(out[self.compiled.output(0)], dtype=np.float32, copy=True))


def _check_shape(pixel_values, expected) -> None:
    if tuple(pixel_values.shape) != expected:
        raise InputError(
            f"the exported depth network takes input {expected[2]}x{expected[3]} but got "
            f"{pixel_values.shape[2]}x{pixel_values.shape[3]}; the export is made for one input size"
        )


def make_runner(
    *,
    model,
    backend: str,
    precision: str,
    device,
    input_shape: tuple[int, int, int, int],
    threads: int,
    compile_model: bool,
    channels_last: bool,
    cache_dir: Path,
    checkpoint: str,
    label: str,
    fingerprint: Optional[Callable[[], str]] = None,
):
    """(runner, export path or None, whether an export was built now)."""
    import torch

    try:
        check_backend_precision(backend, precision)
    except ValueError as exc:  # e.g. half_precision on CUDA with an fp32-only backend
        raise InputError(str(exc)) from None
    if precision == "bf16" and device.type == "cpu" and not cpu_has_bf16():
        raise InputError(f"precision 'bf16': this CPU has no bf16 instructions (AVX512-BF16/AMX); use precision: fp32")
    if backend == "torch":
        if precision == "fp16" and device.type != "cuda":
            raise InputError("precision 'fp16' with backend 'torch' needs CUDA (device: cuda); on the CPU use fp32 or bf16")
        if threads:
            torch.set_num_threads(threads)  # process-wide: torch has no per-model thread pool
        return TorchRunner(model, device, precision, compile_model, channels_last), None, False

    from .export_cache import cached_build, weights_fingerprint

    module = import_backend(backend)
    name_fields = {
        "checkpoint": checkpoint, "family": label, "input_shape": "x".join(map(str, input_shape)),
        "backend": backend, "file_precision": "int8" if precision == "int8" else "fp32",
    }
    built_from = {
        "weights": (fingerprint or (lambda: weights_fingerprint(model)))(),
        "torch": torch.__version__, "transformers": _transformers_version(),
        "backend_version": module.__version__, "opset": ONNX_OPSET,
    }
    if backend == "onnxruntime":
        providers = ["CPUExecutionProvider"]
        if device.type == "cuda":
            if "CUDAExecutionProvider" not in module.get_available_providers():
                raise InputError("backend 'onnxruntime' with device cuda needs onnxruntime-gpu (pip install onnxruntime-gpu); or use device: cpu")
            providers = ["CUDAExecutionProvider", "CPUExecutionProvider"]

        def build(folder: Path) -> None:
            if precision == "int8":
                from onnxruntime.quantization import QuantType, quantize_dynamic

                export_onnx(model, input_shape, folder / "fp32.onnx")
                quantize_dynamic(str(folder / "fp32.onnx"), str(folder / "model.onnx"), weight_type=QuantType.QInt8)
                (folder / "fp32.onnx").unlink()
            else:
                export_onnx(model, input_shape, folder / "model.onnx")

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
        raise InputError("precision 'fp16' with backend 'openvino': this CPU has no fp16 instructions; use fp32 (or bf16 where supported)")
    if precision == "bf16" and "BF16" not in capabilities:
        raise InputError("precision 'bf16' with backend 'openvino': this CPU has no bf16 instructions; use fp32")
    # OpenVINO silently runs bf16 on CPUs that have it unless told otherwise: fp32 must be asked for.
    config = {"INFERENCE_PRECISION_HINT": {"fp32": "f32", "bf16": "bf16", "fp16": "f16"}[precision], "PERFORMANCE_HINT": "LATENCY"}
    if threads:
        config["INFERENCE_NUM_THREADS"] = threads

    def build_onnx(folder: Path) -> None:
        export_onnx(model, input_shape, folder / "model.onnx")

    def load_onnx(path: Path):
        # OpenVINO reads ONNX itself (converting ZoeD_N to IR first peaked far higher in memory).
        # Not its CACHE_DIR blob cache: with openvino 2026.5 a bf16 model reloaded from it gave
        # depths of 1e27 (fp32 then bf16, same folder), so every start compiles afresh.
        return core.compile_model(str(path), "CPU", config)

    compiled, path, built = cached_build(cache_dir, name_fields, built_from, "model.onnx", build_onnx, load_onnx, label)
    return OpenVINORunner(compiled, input_shape), path, built
