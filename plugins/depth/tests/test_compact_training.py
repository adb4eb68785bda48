"""`mononav train-depth` and the compact estimator on tiny generated recordings (no download)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="train-depth needs torch (pip install 'mononav-depth[learned]')")

from mononav_core.errors import ConfigError, InputError
from mononav_core.interfaces import Context
from mononav_core.testing.depth import DepthEstimatorContract
from mononav_core.types import View
from mononav_depth.compact.artifact import META_FILE, WEIGHTS_FILE, read_model_folder
from mononav_depth.compact.estimator import CompactDepthEstimator
from mononav_depth.compact.training.config import load_train_config
from mononav_depth.compact.training.data import split_recordings
from mononav_depth.compact.training.trainer import CHECKPOINT_FILE, train_depth

from compact_fixture import CAMERA, pair, write_config, write_recordings

torch.set_num_threads(1)
quiet = lambda *a, **k: None  # noqa: E731


def _train(tmp_path, name="out", resume=False, append="", **replace):
    cfg = write_config(tmp_path / f"{name}.yaml", tmp_path / "data", tmp_path / name, append, **replace)
    return train_depth(load_train_config(cfg), tmp_path, resume=resume, echo=quiet)


def _train_on(root, out, **replace):
    """Train on the recordings under ``root`` into ``out`` (a folder outside root)."""
    cfg = write_config(out.with_suffix(".yaml"), root / "data", out, **replace)
    return train_depth(load_train_config(cfg), out.parent, echo=quiet)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("compact")
    write_recordings(root / "data")
    return root, _train(root)


def _rows(path):
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_training_lowers_the_loss_and_writes_logs_checkpoint_and_model(trained):
    root, result = trained
    rows = _rows(result.out_dir / "train_log.csv")
    losses = [float(r["loss"]) for r in rows]
    assert len(losses) == 12
    assert np.mean(losses[-3:]) < 0.6 * np.mean(losses[:3])
    val = _rows(result.out_dir / "val_log.csv")
    assert [int(r["epoch"]) for r in val] == [1, 2, 3]
    for name in ("checkpoint.pt", "curves.png", "split.json", "model/model.json", "model/MODEL_CARD.md"):
        assert (result.out_dir / name).is_file(), name
    split = json.loads((result.out_dir / "split.json").read_text())
    assert not set(split["train"]) & set(split["val"])
    meta = json.loads((result.model_dir / META_FILE).read_text())
    assert meta["input_camera"]["width"] == CAMERA.width and meta["validation"]["rel"] == pytest.approx(result.best["rel"])
    # The model declares the error it measured on its validation worlds (map carving and the
    # collision monitor read it through the estimator's error_envelope).
    assert meta["error_envelope"]["log_sigma"] == pytest.approx(result.best["log_sigma_p99"], abs=1e-4)
    assert meta["error_envelope"]["log_sigma"] > 0
    envelope = read_model_folder(result.model_dir).error_envelope
    assert envelope.log_sigma == meta["error_envelope"]["log_sigma"] and "validation" in envelope.source


@pytest.mark.parametrize("backend", ["torch", "onnxruntime", "openvino"])
def test_the_trained_model_runs_in_every_backend_with_the_same_output(trained, backend, tmp_path):
    root, result = trained
    image, _ = pair(np.random.default_rng(7))
    view = View(image, CAMERA, np.eye(4), 0.0)
    ref = CompactDepthEstimator(CompactDepthEstimator.Params(checkpoint=str(result.model_dir), backend="torch",
                                                             warmup_runs=0), Context()).estimate(view).depth_m
    est = CompactDepthEstimator(CompactDepthEstimator.Params(checkpoint=str(result.model_dir), backend=backend,
                                                             cache_dir=str(tmp_path), warmup_runs=1), Context())
    depth = est.estimate(view).depth_m
    assert depth.shape == CAMERA.shape and depth.dtype == np.float32
    assert np.nanstd(ref) > 0.05 * np.nanmean(ref)  # a constant output would make the comparison empty
    np.testing.assert_allclose(depth, ref, rtol=1e-4, atol=1e-5)


def test_resume_takes_the_batches_the_uninterrupted_run_takes(tmp_path):
    write_recordings(tmp_path / "data")
    whole = _train(tmp_path, "whole")
    part = _train(tmp_path, "part", **{"checkpoint_every_steps: 2": "checkpoint_every_steps: 2\n  max_steps: 6"})
    assert part.steps == 6
    resumed = _train(tmp_path, "part", resume=True)
    assert resumed.steps == 12
    a = read_model_folder(whole.model_dir).load_network().state_dict()
    b = torch.load(str(tmp_path / "part" / CHECKPOINT_FILE), weights_only=True)["model"]
    for k in a:
        np.testing.assert_allclose(a[k].numpy(), b[k].numpy(), rtol=1e-4, atol=1e-5, err_msg=k)
    assert [r["step"] for r in _rows(tmp_path / "part" / "train_log.csv")] == [str(s) for s in range(1, 13)]


def test_a_second_run_into_a_trained_folder_is_refused(trained, tmp_path):
    root, result = trained
    cfg = write_config(tmp_path / "again.yaml", root / "data", result.out_dir)
    with pytest.raises(InputError, match="--resume"):
        train_depth(load_train_config(cfg), tmp_path, echo=quiet)


def test_a_corrupt_checkpoint_is_one_line(tmp_path):
    write_recordings(tmp_path / "data")
    out = tmp_path / "out"
    out.mkdir()
    (out / CHECKPOINT_FILE).write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="unreadable checkpoint"):
        _train(tmp_path, resume=True)


def test_resume_with_another_network_is_refused(trained, tmp_path):
    root, result = trained
    copy = tmp_path / "copy"
    shutil.copytree(result.out_dir, copy)
    cfg = write_config(tmp_path / "c.yaml", root / "data", copy, **{"[8, 8, 16, 16, 16]": "[8, 8, 16, 16, 24]"})
    with pytest.raises(InputError, match="other model"):
        train_depth(load_train_config(cfg), tmp_path, resume=True, echo=quiet)


def test_weights_that_do_not_match_their_hash_or_network_are_refused(trained, tmp_path):
    root, result = trained
    folder = tmp_path / "model"
    shutil.copytree(result.model_dir, folder)
    blob = bytearray((folder / WEIGHTS_FILE).read_bytes())
    blob[-1] ^= 0xFF
    (folder / WEIGHTS_FILE).write_bytes(bytes(blob))
    with pytest.raises(InputError, match="sha256"):
        read_model_folder(folder)
    shutil.copy(result.model_dir / WEIGHTS_FILE, folder / WEIGHTS_FILE)
    meta = json.loads((folder / META_FILE).read_text())
    meta["network"]["encoder_channels"] = [8, 8, 16, 16, 32]
    (folder / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(InputError, match="another architecture"):
        read_model_folder(folder).load_network()
    (folder / META_FILE).write_text("{broken")
    with pytest.raises(InputError, match="unreadable"):
        read_model_folder(folder)


def test_fine_tuning_starts_from_the_given_model_and_says_so(trained, tmp_path):
    root, result = trained
    folder = tmp_path / "start"
    shutil.copytree(result.model_dir, folder)
    meta = json.loads((folder / META_FILE).read_text())
    meta["world_seeds"]["train"] = [777]  # as if the start had been trained on other worlds
    (folder / META_FILE).write_text(json.dumps(meta))
    start = read_model_folder(folder)
    # A learning rate too small to move the weights: what comes out is what went in.
    tuned = _train_on(root, tmp_path / "tuned", **{"lr: 0.01": f"lr: 1.0e-9\n  max_steps: 1\n  init_from: '{folder}'"})
    a = start.load_network().state_dict()
    b = torch.load(str(tuned.out_dir / CHECKPOINT_FILE), weights_only=True)["model"]
    convs = [k for k in a if k.endswith("weight") and a[k].ndim == 4]
    for k in convs:
        np.testing.assert_allclose(b[k].numpy(), a[k].numpy(), atol=1e-6, err_msg=k)
    fresh = _train_on(root, tmp_path / "fresh", **{"lr: 0.01": "lr: 1.0e-9\n  max_steps: 1"})
    c = torch.load(str(fresh.out_dir / CHECKPOINT_FILE), weights_only=True)["model"]
    assert any(not np.allclose(c[k].numpy(), a[k].numpy(), atol=1e-3) for k in convs)  # random start differs
    meta = json.loads((tuned.model_dir / META_FILE).read_text())
    assert meta["training"]["init_from"] == {"name": start.name, "weights_sha256": start.weights_sha256}
    assert start.weights_sha256 in (tuned.model_dir / "MODEL_CARD.md").read_text()
    # Its worlds include the ones its start was trained on.
    assert 777 in meta["world_seeds"]["train"] and set(meta["world_seeds"]["train"]) > {777}
    # The starting weights are part of what a resume must agree on.
    cfg = write_config(tmp_path / "again.yaml", root / "data", tuned.out_dir, **{"lr: 0.01": "lr: 1.0e-9"})
    with pytest.raises(InputError, match="other train"):
        train_depth(load_train_config(cfg), tmp_path, resume=True, echo=quiet)


def test_fine_tuning_from_another_network_or_camera_is_one_line(trained, tmp_path):
    root, result = trained
    wider = {"[8, 8, 16, 16, 16]": "[8, 8, 16, 16, 24]", "lr: 0.01": f"lr: 0.01\n  init_from: '{result.model_dir}'"}
    with pytest.raises(InputError, match=r"train\.init_from: .*model\.json holds network"):
        _train_on(root, tmp_path / "wider", **wider)
    with pytest.raises(InputError, match=r"train\.init_from: .*does not exist"):
        _train_on(root, tmp_path / "missing", **{"lr: 0.01": f"lr: 0.01\n  init_from: '{tmp_path / 'nowhere'}'"})


def test_a_recording_without_depth_needs_a_teacher(tmp_path):
    write_recordings(tmp_path / "data", with_depth=False)
    with pytest.raises(InputError, match="no depth images.*teacher"):
        _train(tmp_path)


def test_a_depth_camera_unlike_the_model_camera_is_refused(tmp_path):
    from mononav_core.camera import PinholeCamera

    write_recordings(tmp_path / "data", camera=PinholeCamera(48, 32, 45.0, 45.0, 23.5, 15.5))
    with pytest.raises(InputError, match="is not the model's input camera"):
        _train(tmp_path)


def test_the_same_field_of_view_at_another_resolution_is_resampled(tmp_path):
    write_recordings(tmp_path / "data", camera=CAMERA.scaled(96, 64), frames=4)
    result = _train(tmp_path, **{"epochs: 3": "epochs: 1"})
    assert result.steps == 2


def test_training_views_need_not_be_a_flight(tmp_path):
    """record-training-data draws each frame's pose anywhere in the world: 15 m between frames is
    no broken pose for training (a flight reader refuses it, as it should)."""
    from mononav_core.datasets import read_recording

    folders = write_recordings(tmp_path / "data", frames=4, step_m=15.0)
    with pytest.raises(InputError, match="the camera jumps"):
        read_recording(folders[0])
    result = _train(tmp_path, **{"epochs: 3": "epochs: 1"})
    assert result.steps == 2


def test_one_world_seed_cannot_be_split(tmp_path):
    write_recordings(tmp_path / "data", seeds=(5,))
    with pytest.raises(InputError, match="at least 2 world seeds"):
        _train(tmp_path)


def test_the_split_keeps_a_world_seed_on_one_side(tmp_path):
    folders = [tmp_path / f"{fam}-seed{s:04d}" for s in range(10) for fam in ("straight-hallway", "t-intersection")]
    train, val = split_recordings(folders, 0.2, "seed", seed=0)
    seed_of = lambda p: p.name.split("seed")[1]  # noqa: E731
    assert {seed_of(p) for p in train}.isdisjoint({seed_of(p) for p in val})
    assert len(val) == 4 and len(train) == 16


def test_bad_config_keys_are_one_line(tmp_path):
    cfg = write_config(tmp_path / "bad.yaml", tmp_path / "data", tmp_path / "out", **{"epochs: 3": "epoks: 3"})
    with pytest.raises(ConfigError, match=r"train\.epoks: unknown key"):
        load_train_config(cfg)


def test_the_command_line_reports_a_missing_folder_in_one_line(tmp_path):
    cfg = write_config(tmp_path / "t.yaml", tmp_path / "nowhere", tmp_path / "out")
    proc = subprocess.run([sys.executable, "-m", "mononav_core", "train-depth", str(cfg)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_teacher_labels_recordings_without_depth(tmp_path):
    pytest.importorskip("transformers")
    from mononav_depth.tiny_models import save_tiny_depth_anything

    teacher = save_tiny_depth_anything(tmp_path / "teacher")
    write_recordings(tmp_path / "data", with_depth=False, frames=4)
    result = _train(tmp_path, append=f"teacher: {{type: depth-anything, checkpoint: '{teacher}', warmup_runs: 0, device: cpu}}\n",
                    **{"epochs: 3": "epochs: 1"})
    assert result.steps == 2 and result.best["images"] > 0


class TestCompactDepthContract(DepthEstimatorContract):
    @pytest.fixture
    def view_camera(self):
        return CAMERA

    @pytest.fixture
    def estimator(self, make_estimator):
        return make_estimator()

    @pytest.fixture
    def make_estimator(self, trained):
        root, result = trained
        return lambda: CompactDepthEstimator(
            CompactDepthEstimator.Params(checkpoint=str(result.model_dir), backend="torch", warmup_runs=0), Context())


def _fused(trained, **params):
    root, result = trained
    return CompactDepthEstimator(CompactDepthEstimator.Params(
        checkpoint=str(result.model_dir), backend="torch", warmup_runs=0, stereo={"resolution": [48, 32]}, **params), Context())


def test_stereo_matches_correct_the_network_scale_within_its_bound(trained):
    est = _fused(trained, min_stereo_pixels=10)
    network = np.full(CAMERA.shape, 2.0, np.float32)
    stereo = np.full(CAMERA.shape, np.nan, np.float32)
    stereo[:5, :] = 2.4  # 240 matched pixels read 20 % farther
    np.testing.assert_allclose(est._fuse(network, stereo), 2.4, rtol=1e-6)
    stereo[:5, :] = 4.0  # a 2x disagreement is bounded by max_scale_correction (1.3)
    np.testing.assert_allclose(est._fuse(network, stereo), 2.6, rtol=1e-6)
    stereo[:5, :] = np.nan
    stereo[0, :3] = 9.0  # too few matches: the network's depth as it is
    np.testing.assert_array_equal(est._fuse(network, stereo), network)


def test_replace_fusion_keeps_the_stereo_depth_where_it_matched(trained):
    est = _fused(trained, min_stereo_pixels=10, fusion="replace")
    network = np.full(CAMERA.shape, 2.0, np.float32)
    stereo = np.full(CAMERA.shape, np.nan, np.float32)
    stereo[:5, :] = np.linspace(2.2, 2.6, CAMERA.width, dtype=np.float32)
    out = est._fuse(network, stereo)
    np.testing.assert_array_equal(out[:5], stereo[:5])
    np.testing.assert_allclose(out[5:], 2.0 * np.median(stereo[:5] / 2.0), rtol=1e-6)


def test_with_stereo_the_first_view_without_history_still_has_depth(trained):
    est = _fused(trained)
    assert est.history_frames == 8
    image, _ = pair(np.random.default_rng(4))
    depth = est.estimate(View(image, CAMERA, np.eye(4), 0.0), ()).depth_m
    assert np.isfinite(depth).all() and est.last_scale == 1.0
