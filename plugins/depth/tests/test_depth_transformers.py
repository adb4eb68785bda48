"""ZoeDepth and Depth Anything through transformers, with tiny random checkpoints (no download)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the learned estimators need torch (pip install 'mononav-depth[learned]')")
pytest.importorskip("transformers", reason="the learned estimators need transformers")

from mononav_core.camera import KINECT
from mononav_core.errors import InputError
from mononav_core.interfaces import Context
from mononav_core.testing.depth import DepthEstimatorContract, make_view
from mononav_depth.depth_anything import DepthAnythingEstimator
from mononav_depth.tiny_models import save_tiny_depth_anything, save_tiny_zoedepth
from mononav_depth.transformers_runtime import resize_depth
from mononav_depth.zoedepth import ZoeDepthEstimator

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def zoe_folder(tmp_path_factory):
    return save_tiny_zoedepth(tmp_path_factory.mktemp("tiny-zoedepth"))


@pytest.fixture(scope="module")
def da_folder(tmp_path_factory):
    return save_tiny_depth_anything(tmp_path_factory.mktemp("tiny-depth-anything"))


def build(cls, folder, **kw):
    kw.setdefault("warmup_runs", 0)
    kw.setdefault("device", "cpu")
    kw.setdefault("backend", "torch")  # these are torch-path tests; the runtimes: test_depth_backends*.py
    return cls(cls.Params(checkpoint=str(folder), **kw), Context(seed=0))


class TestZoeDepthContract(DepthEstimatorContract):
    @pytest.fixture(scope="class")
    def estimator(self, zoe_folder):
        return build(ZoeDepthEstimator, zoe_folder, flip_augmentation=False)


class TestDepthAnythingContract(DepthEstimatorContract):
    @pytest.fixture(scope="class")
    def estimator(self, da_folder):
        return build(DepthAnythingEstimator, da_folder)

    @pytest.fixture
    def make_estimator(self, da_folder):
        return lambda: build(DepthAnythingEstimator, da_folder)


@pytest.mark.parametrize("cls,folder", [(ZoeDepthEstimator, "zoe_folder"), (DepthAnythingEstimator, "da_folder")])
def test_estimate_resized_to_any_view_camera(cls, folder, request):
    est = build(cls, request.getfixturevalue(folder), warmup_runs=2)
    assert est.input_camera == KINECT
    assert est.warmup_s > 0
    cam = KINECT.scaled(200, 150)
    depth = est.estimate(make_view(cam), ())
    assert depth.depth_m.shape == (150, 200) and depth.depth_m.dtype == np.float32
    assert depth.camera == cam
    assert np.all(np.isfinite(depth.depth_m)) and np.all(depth.depth_m > 0)
    assert float(depth.depth_m.std()) > 0, "a randomised model should not predict one constant"


def test_zoedepth_flip_augmentation_averages_both_passes(zoe_folder):
    plain = build(ZoeDepthEstimator, zoe_folder, flip_augmentation=False)
    flip = build(ZoeDepthEstimator, zoe_folder, flip_augmentation=True)
    view = make_view(KINECT.scaled(160, 120))
    mirrored = type(view)(np.ascontiguousarray(view.image[:, ::-1]), view.camera, view.T_world_camera, 0.0)
    a = flip.estimate(view).depth_m
    # flip-averaged depth of a mirrored image is the mirror of the flip-averaged depth
    b = flip.estimate(mirrored).depth_m[:, ::-1]
    np.testing.assert_allclose(a, b, rtol=2e-3, atol=1e-4)
    assert not np.allclose(a, plain.estimate(view).depth_m, rtol=1e-6, atol=1e-7)


def test_nan_in_model_output_is_marked_invalid(da_folder):
    est = build(DepthAnythingEstimator, da_folder)
    real_forward = est.model.forward

    def forward_with_nan(*args, **kwargs):
        out = real_forward(*args, **kwargs)
        out.predicted_depth[..., :10, :10] = float("nan")
        return out

    est.model.forward = forward_with_nan
    d = est.estimate(make_view(KINECT.scaled(160, 120))).depth_m
    assert np.isnan(d[:5, :5]).all(), "pixels fed by NaN model output must be NaN"
    assert np.isfinite(d[-40:, -40:]).all(), "NaN must not spread over the image"


def test_resize_depth_keeps_invalid_out_of_valid():
    d = torch.full((8, 8), 2.0)
    d[:4, :4] = float("nan")
    d[6, 6] = -1.0
    out = resize_depth(d, (16, 16)).numpy()
    assert np.isnan(out[:8, :8]).all() and np.isnan(out[12:14, 12:14]).all()
    valid = out[np.isfinite(out)]
    np.testing.assert_allclose(valid, 2.0, rtol=1e-5)


def test_missing_folder_says_what_it_should_contain(tmp_path):
    with pytest.raises(InputError, match=r"does not exist; it should contain config.json, model weights .* preprocessor_config.json"):
        build(ZoeDepthEstimator, tmp_path / "no-such-folder")


def test_folder_without_weights_names_what_lacks(tmp_path, zoe_folder):
    (tmp_path / "config.json").write_text((zoe_folder / "config.json").read_text())
    with pytest.raises(InputError, match=r"lacks preprocessor_config.json, model weights"):
        build(ZoeDepthEstimator, tmp_path)


def test_unreadable_weights_are_one_line(tmp_path, zoe_folder):
    for name in ("config.json", "preprocessor_config.json"):
        (tmp_path / name).write_text((zoe_folder / name).read_text())
    (tmp_path / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(InputError, match="could not be read") as info:
        build(ZoeDepthEstimator, tmp_path)
    assert "\n" not in str(info.value)


def test_relative_folder_resolves_against_the_config_dir(zoe_folder):
    est = ZoeDepthEstimator(
        ZoeDepthEstimator.Params(checkpoint=zoe_folder.name, warmup_runs=0, device="cpu", backend="torch"),
        Context(config_dir=zoe_folder.parent),
    )
    assert est.estimate(make_view(KINECT.scaled(64, 48))).depth_m.shape == (48, 64)


def test_hub_id_without_weights_says_download_first(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # never touch the network in tests
    with pytest.raises(InputError, match=r"download them first, e\.g\. `huggingface-cli download mononav-test/no-such-model`"):
        build(ZoeDepthEstimator, "mononav-test/no-such-model")


def test_relative_depth_checkpoint_is_refused(tmp_path, da_folder):
    import json

    for f in da_folder.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["depth_estimation_type"] = "relative"
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(InputError, match="metric checkpoint is needed"):
        build(DepthAnythingEstimator, tmp_path)


def test_device_and_precision_options(zoe_folder):
    with pytest.raises(ValueError, match="expected 'auto', 'cpu'"):
        ZoeDepthEstimator.Params(device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA is not available"):
            build(ZoeDepthEstimator, zoe_folder, device="cuda")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est = build(ZoeDepthEstimator, zoe_folder, device="auto", half_precision=True)
        assert est.device.type == "cpu" and est.dtype == torch.float32
        assert any("CUDA only" in str(w.message) for w in caught)
    with pytest.raises(ValueError):
        ZoeDepthEstimator.Params(warmup_runs=-1)
