"""Issue 27 item 2: exports made once in a bounded child process, compiled models loaded without
the torch network, OpenVINO the default on the CPU, bf16 detected, int8 post-training quantisation.

Tiny random checkpoints (tiny_models.py) drawn with a weight scale at which the depth varies over
the image, and the shipped compact model. Every child export costs a fresh Python start (torch
import), so the tests share module-scoped caches where they can.
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the learned estimators need torch (pip install 'mononav-depth[learned]')")
pytest.importorskip("transformers", reason="the learned estimators need transformers")

from mononav_core.camera import KINECT
from mononav_core.errors import InputError
from mononav_core.interfaces import Context
from mononav_core.testing.depth import make_view
from mononav_depth import export_cache, inference_backends
from mononav_depth.depth_anything import DepthAnythingEstimator
from mononav_depth.tiny_models import depth_spread, save_tiny_depth_anything

torch.set_num_threads(1)
SPREAD_STD = 0.15  # as test_depth_backends.py: depth CV ~0.15 on a hallway view
FP32_RTOL = 1e-3  # fp32 runtimes against torch fp32, max relative difference per pixel


def _have(module: str) -> bool:
    return inference_backends.installed(module)


needs_openvino = pytest.mark.skipif(not _have("openvino"), reason="openvino is not installed")
needs_onnxruntime = pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")


@pytest.fixture(scope="module")
def da_folder(tmp_path_factory):
    return save_tiny_depth_anything(tmp_path_factory.mktemp("tiny-da") / "ckpt", init_std=SPREAD_STD)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("export-cache")


@pytest.fixture(scope="module")
def view():
    return make_view(KINECT.scaled(160, 120))


def build(folder, cache_dir, **kw):
    kw.setdefault("warmup_runs", 0)
    kw.setdefault("device", "cpu")
    kw.setdefault("input_camera", "kinect-320x240")
    cls = DepthAnythingEstimator
    return cls(cls.Params(checkpoint=str(folder), cache_dir=str(cache_dir), **kw), Context(seed=0))


def rel_diff(a, b):
    r = np.abs(a - b) / np.abs(b)
    return float(r.max()), float(r.mean())


@pytest.fixture(scope="module")
def reference(da_folder, cache, view):
    depth = build(da_folder, cache, backend="torch").estimate(view).depth_m
    assert depth_spread(depth)[0] > 0.05, "reference depth is near-constant: a comparison would prove nothing"
    return depth


@needs_openvino
def test_openvino_is_the_default_on_the_cpu_and_equals_torch_fp32(da_folder, cache, view, reference):
    est = build(da_folder, cache)  # backend auto, precision fp32
    assert est.backend == "openvino" and est.precision == "fp32"
    assert est.export_path.name == "model.xml" and est.exported_now
    worst, mean = rel_diff(est.estimate(view).depth_m, reference)
    assert worst < FP32_RTOL, f"openvino fp32 differs from torch fp32 by {worst:.2g} (mean {mean:.2g})"
    manifest = json.loads((est.export_path.parent / "manifest.json").read_text())
    info = manifest["export"]
    # the child measured its own peak and ran under the address-space bound
    # (peak RSS and peak address space come from two sources, getrusage and /proc: not comparable)
    assert info["peak_rss_mb"] > 0 and info["peak_vm_mb"] > 0
    assert info["memory_limit_mb"] == export_cache.default_memory_limit_mb()
    assert len(manifest["built_from"]["weights"]) == 64  # sha256 of the weight files


@needs_openvino
def test_a_warm_start_never_builds_the_torch_model(da_folder, cache, view, reference, monkeypatch):
    from transformers import DepthAnythingForDepthEstimation

    build(da_folder, cache, backend="openvino")  # the entry exists (built by the child)

    def refuse(*args, **kwargs):
        raise AssertionError("the torch model was loaded in the flying process")

    monkeypatch.setattr(DepthAnythingForDepthEstimation, "from_pretrained", refuse)
    monkeypatch.setattr(DepthAnythingForDepthEstimation, "__init__", refuse)
    est = build(da_folder, cache, backend="openvino")
    assert not est.exported_now and est.model is None
    assert est.model_config.depth_estimation_type == "metric"  # read from config.json alone
    assert rel_diff(est.estimate(view).depth_m, reference)[0] < FP32_RTOL


@needs_onnxruntime
def test_an_export_over_its_memory_bound_is_one_line_and_the_process_goes_on(da_folder, tmp_path, view, reference):
    # 200 MB of address space cannot even hold the interpreter with torch imported (~1 GB virtual)
    with pytest.raises(InputError, match=r"ran out of its memory bound \(200 MB address space.*MONONAV_EXPORT_MEMORY_MB") as info:
        build(da_folder, tmp_path, backend="onnxruntime", export_memory_mb=200)
    assert "\n" not in str(info.value)
    assert not list(tmp_path.glob("depth-anything-*/model.onnx")), "no entry is published by a failed export"
    est = build(da_folder, tmp_path, backend="onnxruntime", export_memory_mb=0)  # 0: unbounded
    assert est.exported_now and rel_diff(est.estimate(view).depth_m, reference)[0] < FP32_RTOL


def test_memory_limit_setting_is_checked(monkeypatch):
    monkeypatch.setenv(export_cache.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(InputError, match=r"\$MONONAV_EXPORT_MEMORY_MB: expected a whole number of MB, got 'lots'"):
        export_cache.default_memory_limit_mb()
    monkeypatch.setenv(export_cache.MEMORY_LIMIT_ENV, "4096")
    assert export_cache.default_memory_limit_mb() == 4096


def test_file_fingerprint_follows_the_bytes_and_is_memoised(tmp_path, monkeypatch):
    a = tmp_path / "w.bin"
    a.write_bytes(b"x" * 1000)
    first = export_cache.file_fingerprint([a], tmp_path / "memo")
    assert (tmp_path / "memo" / export_cache.HASH_MEMO).is_file()
    real_open = open
    reads = []

    def counting_open(path, *args, **kwargs):
        reads.append(str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr("builtins.open", counting_open)
    assert export_cache.file_fingerprint([a], tmp_path / "memo") == first
    assert str(a) not in reads, "an unchanged file is not read again"
    monkeypatch.undo()
    a.write_bytes(b"y" * 1000)  # same size, new bytes (and mtime)
    assert export_cache.file_fingerprint([a], tmp_path / "memo") != first


def test_bf16_is_detected_not_assumed(monkeypatch):
    monkeypatch.setattr(inference_backends, "openvino_capabilities", lambda: {"FP32", "INT8"})
    assert inference_backends.resolve_precision("openvino", "auto") == "fp32"
    monkeypatch.setattr(inference_backends, "openvino_capabilities", lambda: {"FP32", "BF16", "INT8"})
    assert inference_backends.resolve_precision("openvino", "auto") == "bf16"
    assert inference_backends.resolve_precision("onnxruntime", "auto") == "fp32"  # it has no bf16 path here
    assert inference_backends.resolve_precision("torch", "auto") == "fp32"
    monkeypatch.setattr(inference_backends, "cpu_flags", lambda: {"avx512f", "avx512_bf16"})
    report = inference_backends.cpu_bf16_report()
    assert "avx512_bf16: yes" in report and "amx_bf16: no" in report and "openvino CPU: BF16/FP32/INT8" in report


def test_auto_backend_order(monkeypatch):
    monkeypatch.setattr(inference_backends, "installed", lambda name: name == "onnxruntime")
    assert inference_backends.resolve_backend("auto", "cpu", "fp32") == "onnxruntime"
    assert inference_backends.resolve_backend("auto", "cpu", "bf16") == "torch"  # onnxruntime has no bf16
    monkeypatch.setattr(inference_backends, "installed", lambda name: True)
    assert inference_backends.resolve_backend("auto", "cpu", "fp32") == "openvino"
    assert inference_backends.resolve_backend("auto", "cuda", "fp32") == "torch"


@needs_openvino
def test_bf16_on_a_cpu_without_it_names_the_flags(da_folder, cache):
    if "BF16" in inference_backends.openvino_capabilities():
        pytest.skip("this CPU has bf16: the refusal cannot be shown")
    with pytest.raises(InputError, match=r"precision 'bf16' with backend 'openvino': this CPU has no bf16 instructions \(avx512f: "):
        build(da_folder, cache, backend="openvino", precision="bf16")
    assert build(da_folder, cache, backend="openvino", precision="auto").precision == "fp32"


@pytest.mark.parametrize("backend", [pytest.param("onnxruntime", marks=needs_onnxruntime), pytest.param("openvino", marks=needs_openvino)])
def test_static_int8_is_a_separate_export_close_to_fp32(backend, da_folder, cache, view, reference):
    est = build(da_folder, cache, backend=backend, precision="int8")
    assert est.exported_now and "int8-static" in json.loads((est.export_path.parent / "manifest.json").read_text())["name"]["file_precision"]
    manifest = json.loads((est.export_path.parent / "manifest.json").read_text())
    assert manifest["export"]["calibration_views"] == inference_backends.CALIBRATION_VIEWS
    depth = est.estimate(view).depth_m
    assert np.isfinite(depth).all() and (depth > 0).all()
    worst, mean = rel_diff(depth, reference)
    assert 0 < worst and mean < 0.05, (worst, mean)


# -- the compact network -------------------------------------------------------------------------
@needs_openvino
def test_compact_on_openvino_never_loads_the_network_here(tmp_path, monkeypatch):
    from mononav_depth.compact.artifact import ModelFolder, shipped_model_dir
    from mononav_depth.compact.estimator import CompactDepthEstimator as C

    if not (shipped_model_dir() / "model.json").is_file():
        pytest.skip("no shipped compact model")
    ref_est = C(C.Params(backend="torch", warmup_runs=0, cache_dir=str(tmp_path)), Context())
    views = [make_view(ref_est.input_camera, seed=s, frame_index=s) for s in range(3)]
    ref = [ref_est.estimate(v).depth_m for v in views]

    def refuse(self):
        raise AssertionError("the compact network was loaded in the flying process")

    monkeypatch.setattr(ModelFolder, "load_network", refuse)  # the child is another process: unaffected
    for attempt in ("cold", "warm"):
        est = C(C.Params(backend="openvino", warmup_runs=0, cache_dir=str(tmp_path)), Context())
        assert est.exported_now == (attempt == "cold")
        worst = max(rel_diff(est.estimate(v).depth_m, r)[0] for v, r in zip(views, ref))
        assert worst < FP32_RTOL, (attempt, worst)


def test_the_export_child_reports_a_failure_in_one_line(tmp_path):
    with pytest.raises(InputError, match=r"^demo export: the export failed in its child process \(ModuleNotFoundError: No module named 'no_such_module_h8'\)$"):
        export_cache.run_in_child("no_such_module_h8:f", {}, 0, "demo export")


@needs_onnxruntime
def test_cache_rebuilds_older_export_formats(da_folder, tmp_path, caplog, monkeypatch):
    calls = []

    def fake_child(target, kwargs, limit, what):
        from pathlib import Path

        Path(kwargs["folder"], "model.onnx").write_bytes(b"onnx")
        calls.append(kwargs["backend"])
        return {"peak_rss_mb": 1.0, "peak_vm_mb": 2.0, "seconds": 0.0}

    monkeypatch.setattr(export_cache, "run_in_child", fake_child)
    source = inference_backends.ExportSource(model_id="m", loader="x:y", fingerprint="f" * 64)
    kwargs = dict(backend="onnxruntime", precision="fp32", device=torch.device("cpu"), input_shape=(1, 3, 8, 8),
                  threads=1, cache_dir=tmp_path, label="demo", source=source)
    loads = []
    import onnxruntime

    monkeypatch.setattr(onnxruntime, "InferenceSession", lambda path, **kw: loads.append(path) or object())
    _, path, built = inference_backends.make_runner(**kwargs)
    assert built and calls == ["onnxruntime"]
    manifest = json.loads((path.parent / "manifest.json").read_text())
    manifest["built_from"]["export_format"] = "1"
    (path.parent / "manifest.json").write_text(json.dumps(manifest))
    with caplog.at_level(logging.WARNING, logger="mononav_core.depth.export"):
        _, _, built = inference_backends.make_runner(**kwargs)
    assert built and "stale (export_format changed)" in caplog.records[0].getMessage()
    _, _, built = inference_backends.make_runner(**kwargs)
    assert not built and len(calls) == 2 and len(loads) == 3
