"""ONNX Runtime / OpenVINO / torch backends of the learned estimators, on tiny random checkpoints.

The checkpoints are drawn with a weight scale at which the depth map varies over the image
(the default tiny init answers nearly one depth everywhere, which would let any comparison
pass): every equivalence test first asserts the reference's spread.
"""

from __future__ import annotations

import json
import logging
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the learned estimators need torch (pip install 'mononav-depth[learned]')")
pytest.importorskip("transformers", reason="the learned estimators need transformers")

from mononav_core.camera import KINECT
from mononav_core.config import validate_model
from mononav_core.errors import ConfigError, InputError
from mononav_core.interfaces import Context
from mononav_core.testing.depth import make_view
from mononav_depth import inference_backends
from mononav_depth.depth_anything import DepthAnythingEstimator
from mononav_depth.tiny_models import depth_spread, save_tiny_depth_anything, save_tiny_zoedepth
from mononav_depth.zoedepth import ZoeDepthEstimator

torch.set_num_threads(1)

# A std at which both tiny families give a depth CV of ~0.15 on a hallway frame (randomise_until_spread).
SPREAD_STD = 0.15
FP32_RTOL = 1e-3  # the bound for fp32 backends against torch fp32


def _have(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


EXPORT_BACKENDS = [
    pytest.param(b, marks=pytest.mark.skipif(not _have(b), reason=f"{b} is not installed (pip install 'mononav-depth[learned]')"))
    for b in ("onnxruntime", "openvino")
]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny-spread")
    return {
        "zoedepth": save_tiny_zoedepth(root / "zoe", init_std=SPREAD_STD),
        "depth-anything": save_tiny_depth_anything(root / "da", init_std=SPREAD_STD),
    }


FAMILIES = {"zoedepth": ZoeDepthEstimator, "depth-anything": DepthAnythingEstimator}


def build(name, folder, cache_dir, **kw):
    cls = FAMILIES[name]
    kw.setdefault("warmup_runs", 0)
    kw.setdefault("device", "cpu")
    kw.setdefault("input_camera", "kinect-320x240")
    if name == "zoedepth":
        kw.setdefault("flip_augmentation", True)  # the flip pass runs the exported net twice
    return cls(cls.Params(checkpoint=str(folder), cache_dir=str(cache_dir), **kw), Context(seed=0))


@pytest.fixture(scope="module")
def view():
    return make_view(KINECT.scaled(160, 120))


def rel_diff(a, b):
    r = np.abs(a - b) / np.abs(b)
    return float(r.max()), float(r.mean())


@pytest.fixture(scope="module")
def da_onnx_cache(folders, tmp_path_factory):
    """An export cache holding the tiny depth-anything's fp32 onnxruntime export, made once (an
    export is a child process with torch imported, ~9 CPU s): the tests that need a good export
    to start from copy it (warm()) instead of exporting their own."""
    cache = tmp_path_factory.mktemp("da-onnx-cache")
    assert build("depth-anything", folders["depth-anything"], cache, backend="onnxruntime").exported_now
    return cache


def warm(cache: Path, tmp_path: Path) -> Path:
    """``tmp_path`` holding a copy of ``cache`` (a found export, as on a second start)."""
    shutil.copytree(cache, tmp_path, dirs_exist_ok=True)
    return tmp_path


@pytest.mark.parametrize("backend", EXPORT_BACKENDS)
@pytest.mark.parametrize("family", list(FAMILIES))
def test_export_load_infer_matches_torch_fp32(family, backend, folders, view, tmp_path):
    ref = build(family, folders[family], tmp_path, backend="torch").estimate(view).depth_m
    cv, _ = depth_spread(ref)
    assert cv > 0.05, f"reference depth is near-constant (cv {cv:.2g}): the comparison would prove nothing"

    first = build(family, folders[family], tmp_path, backend=backend)
    assert first.exported_now and first.export_path.is_file()
    assert first.export_path.parent.parent == tmp_path
    depth = first.estimate(view)
    assert depth.depth_m.shape == ref.shape and depth.camera == view.camera
    worst, mean = rel_diff(depth.depth_m, ref)
    assert worst < FP32_RTOL, f"{backend} fp32 differs from torch fp32 by {worst:.2g} (mean {mean:.2g})"

    again = build(family, folders[family], tmp_path, backend=backend)
    assert not again.exported_now and again.export_path == first.export_path, "the export must be reused"
    np.testing.assert_array_equal(again.estimate(view).depth_m, depth.depth_m)


@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_int8_is_opt_in_and_changes_the_output_a_little(folders, view, tmp_path, da_onnx_cache):
    fp32 = build("depth-anything", folders["depth-anything"], warm(da_onnx_cache, tmp_path), backend="onnxruntime")
    int8 = build("depth-anything", folders["depth-anything"], tmp_path, backend="onnxruntime", precision="int8")
    assert int8.export_path != fp32.export_path, "int8 and fp32 exports are different files"
    a, b = int8.estimate(view).depth_m, fp32.estimate(view).depth_m
    assert np.isfinite(a).all() and (a > 0).all()
    worst, mean = rel_diff(a, b)
    assert 0 < worst and mean < 0.05, (worst, mean)


def test_torch_bf16_runs_where_the_cpu_has_it(folders, view, tmp_path):
    if not inference_backends.cpu_has_bf16():
        with pytest.raises(InputError, match="no bf16 instructions"):
            build("depth-anything", folders["depth-anything"], tmp_path, backend="torch", precision="bf16")
        return
    ref = build("depth-anything", folders["depth-anything"], tmp_path, backend="torch").estimate(view).depth_m
    bf16 = build("depth-anything", folders["depth-anything"], tmp_path, backend="torch", precision="bf16").estimate(view).depth_m
    worst, mean = rel_diff(bf16, ref)
    assert 0 < worst < 0.1 and mean < 0.02, (worst, mean)


def test_torch_channels_last_is_the_same_computation(folders, view, tmp_path):
    ref = build("zoedepth", folders["zoedepth"], tmp_path, backend="torch").estimate(view).depth_m
    cl = build("zoedepth", folders["zoedepth"], tmp_path, channels_last=True).estimate(view).depth_m
    assert rel_diff(cl, ref)[0] < 1e-4


def test_input_size_sets_what_the_network_sees(folders, view, tmp_path):
    est = build("depth-anything", folders["depth-anything"], tmp_path, input_size=(56, 84))
    assert est.input_shape == (1, 3, 56, 84)
    assert est.estimate(view).depth_m.shape == (120, 160)


def test_input_size_off_the_patch_grid_is_one_line(folders, tmp_path):
    with pytest.raises(InputError, match=r"input_size 50x84 breaks the model's multiple-of-14 rule; e\.g\. input_size: \[56, 84\]") as info:
        build("depth-anything", folders["depth-anything"], tmp_path, input_size=(50, 84))
    assert "\n" not in str(info.value)


# -- the export cache ---------------------------------------------------------------------------
@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_corrupt_export_is_rebuilt_with_one_notice(folders, view, tmp_path, caplog, da_onnx_cache):
    est = build("depth-anything", folders["depth-anything"], warm(da_onnx_cache, tmp_path), backend="onnxruntime")
    assert not est.exported_now
    good = est.estimate(view).depth_m
    est.export_path.write_bytes(est.export_path.read_bytes()[:1000])  # a truncated file
    with caplog.at_level(logging.WARNING, logger="mononav_core.depth.export"):
        rebuilt = build("depth-anything", folders["depth-anything"], tmp_path, backend="onnxruntime")
    assert rebuilt.exported_now
    notices = [r.getMessage() for r in caplog.records]
    assert len(notices) == 1 and "is corrupt" in notices[0] and "rebuilding" in notices[0] and "\n" not in notices[0]
    np.testing.assert_array_equal(rebuilt.estimate(view).depth_m, good)

    (rebuilt.export_path.parent / "manifest.json").write_text("{not json")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="mononav_core.depth.export"):
        assert build("depth-anything", folders["depth-anything"], tmp_path, backend="onnxruntime").exported_now
    assert "manifest unreadable" in caplog.records[0].getMessage()


@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_changed_weights_make_the_export_stale(view, tmp_path, caplog):
    folder = save_tiny_depth_anything(tmp_path / "ckpt", seed=1, init_std=SPREAD_STD)
    old = build("depth-anything", folder, tmp_path / "cache", backend="onnxruntime").estimate(view).depth_m
    save_tiny_depth_anything(folder, seed=2, init_std=SPREAD_STD)  # the same folder, new weights
    with caplog.at_level(logging.WARNING, logger="mononav_core.depth.export"):
        est = build("depth-anything", folder, tmp_path / "cache", backend="onnxruntime")
    assert est.exported_now
    assert any("stale (weights changed)" in r.getMessage() for r in caplog.records)
    ref = build("depth-anything", folder, tmp_path / "cache", backend="torch").estimate(view).depth_m
    new = est.estimate(view).depth_m
    assert rel_diff(new, ref)[0] < FP32_RTOL and not np.allclose(new, old)


@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_backend_version_is_part_of_the_key(folders, tmp_path, monkeypatch, caplog, da_onnx_cache):
    assert not build("depth-anything", folders["depth-anything"], warm(da_onnx_cache, tmp_path), backend="onnxruntime").exported_now
    import onnxruntime

    monkeypatch.setattr(onnxruntime, "__version__", "0.0.1-test")
    with caplog.at_level(logging.WARNING, logger="mononav_core.depth.export"):
        est = build("depth-anything", folders["depth-anything"], tmp_path, backend="onnxruntime")
    assert est.exported_now and "stale (backend_version changed)" in caplog.records[0].getMessage()
    manifest = json.loads((est.export_path.parent / "manifest.json").read_text())
    assert manifest["built_from"]["backend_version"] == "0.0.1-test"


@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_other_input_size_is_another_export(folders, tmp_path, da_onnx_cache):
    a = build("depth-anything", folders["depth-anything"], warm(da_onnx_cache, tmp_path), backend="onnxruntime")
    b = build("depth-anything", folders["depth-anything"], tmp_path, backend="onnxruntime", input_size=(56, 84))
    assert a.export_path != b.export_path and b.exported_now


# -- the params' one-line errors ----------------------------------------------------------------
@pytest.mark.parametrize(
    "data,message",
    [
        ({"backend": "tensorrt"}, r"^depth\.backend: Input should be 'auto', 'torch', 'onnxruntime' or 'openvino'"),
        ({"backend": "onnxruntime", "precision": "bf16"}, r"^depth: precision 'bf16' is not supported by backend 'onnxruntime' \(it supports fp32, int8\)"),
        ({"backend": "torch", "precision": "int8"}, r"int8 is offered by onnxruntime"),
        ({"precision": "int4"}, r"^depth\.precision: Input should be 'fp32', 'bf16', 'fp16', 'int8' or 'auto'"),
        ({"backend": "openvino", "compile": True}, r"compile and channels_last apply to backend 'torch' only"),
        ({"threads": -1}, r"^depth\.threads:"),
        ({"input_size": [0, 14]}, r"^depth\.input_size"),
    ],
)
def test_param_mistakes_are_one_line(data, message):
    with pytest.raises(ConfigError, match=message) as info:
        validate_model(DepthAnythingEstimator.Params, data, "depth", Path("."))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_missing_backend_package_says_how_to_install(backend, folders, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, backend, None)  # import fails as if not installed
    with pytest.raises(InputError, match=rf"backend '{backend}' needs the {backend} package: pip install 'mononav-depth\[learned\]'"):
        build("depth-anything", folders["depth-anything"], tmp_path, backend=backend)


def test_fp16_on_cpu_torch_is_refused(folders, tmp_path):
    if torch.cuda.is_available():
        pytest.skip("CUDA present: fp16 is allowed")
    with pytest.raises(InputError, match="precision 'fp16' with backend 'torch' needs CUDA"):
        build("depth-anything", folders["depth-anything"], tmp_path, backend="torch", precision="fp16")


@pytest.mark.skipif(not _have("onnxruntime"), reason="onnxruntime is not installed")
def test_mononav_run_with_onnxruntime_and_a_local_checkpoint(tmp_path, monkeypatch):
    """The issue's "done when": `mononav run configs/default.yaml --set 'depth={type: depth-anything,
    backend: onnxruntime, checkpoint: DIR}'` flies with a local (tiny) checkpoint folder."""
    from mononav_core.cli import main

    repo = Path(__file__).resolve().parents[3]
    folder = save_tiny_depth_anything(tmp_path / "ckpt", max_depth_m=6)
    monkeypatch.setenv("MONONAV_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "run"
    status = main([
        "run", str(repo / "configs" / "default.yaml"),
        "--set", f"depth={{type: depth-anything, backend: onnxruntime, checkpoint: {folder}, input_camera: kinect-320x240, warmup_runs: 0}}",
        "--set", "run.max_time_s=3", "--output", str(out),
    ])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"] is None and summary["frames"] > 0, summary
    assert status in (0, 1), status
    assert list((tmp_path / "cache").glob("depth-export/depth-anything-*/model.onnx")), "the run used the onnxruntime export"


@pytest.mark.skipif(not _have("openvino"), reason="openvino is not installed")
def test_openvino_bf16_reloaded_from_the_cache_stays_right(folders, view, tmp_path):
    import openvino

    if "BF16" not in openvino.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES"):
        with pytest.raises(InputError, match="no bf16 instructions"):
            build("zoedepth", folders["zoedepth"], tmp_path, backend="openvino", precision="bf16")
        return
    ref = build("zoedepth", folders["zoedepth"], tmp_path, backend="torch").estimate(view).depth_m
    build("zoedepth", folders["zoedepth"], tmp_path, backend="openvino").estimate(view)  # fp32 first, same cache
    for _ in range(2):  # a blob cache once returned 1e27 here on the second bf16 load
        est = build("zoedepth", folders["zoedepth"], tmp_path, backend="openvino", precision="bf16")
        worst, mean = rel_diff(est.estimate(view).depth_m, ref)
        assert worst < 0.05 and mean < 0.01, (worst, mean)
