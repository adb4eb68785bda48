"""The compact model shipped inside mononav-depth: the file users get is the file we trained and
measured (hash pinned here), its metadata says which worlds it saw, and the default estimator
loads it and gives metric depth on a simulator view."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mononav_core.camera import KINECT
from mononav_depth.compact.artifact import read_model_folder, sha256_file, shipped_model_dir

# The weights measured in docs/results.md and docs/perception.md. A retrained model changes this
# line in the same commit as the figures (docs/training.md: "Shipping a new model").
SHIPPED_WEIGHTS_SHA256 = "79045b6b05614b29e76b65c44c3f6698d2374acbd0c5a341560fbb224a590ca2"
HELD_OUT_SEED_START = 1000  # every seed from here up is for evaluation only (docs/training.md)


@pytest.fixture(scope="module")
def shipped():
    folder = shipped_model_dir()
    assert (folder / "model.json").is_file(), f"the shipped model is missing from {folder}"
    return read_model_folder(folder)


def test_shipped_weights_are_the_measured_ones(shipped):
    assert sha256_file(shipped.weights_path) == SHIPPED_WEIGHTS_SHA256
    assert shipped.weights_sha256 == SHIPPED_WEIGHTS_SHA256  # model.json agrees (read_model_folder checked the file)
    assert shipped.weights_path.stat().st_size < 20 * 2**20  # small enough for the repository and a wheel


def test_shipped_metadata_names_its_worlds_and_camera(shipped):
    meta = json.loads((shipped.folder / "model.json").read_text())
    seeds = meta["world_seeds"]
    assert seeds["train"] and seeds["validation"]
    assert not set(seeds["train"]) & set(seeds["validation"])  # split by world, not by frame
    every = seeds["train"] + seeds["validation"]
    assert max(every) < HELD_OUT_SEED_START
    # The suites' seeds (standard 0-9, held-out 100-109) were never trained on.
    assert not set(every) & (set(range(10)) | set(range(100, 110)))
    cam = shipped.input_camera
    # The Kinect's field of view (the paper's ZoeD_N camera) at a quarter of its size.
    assert (cam.width, cam.height) == (160, 160 * KINECT.height // KINECT.width)
    assert cam.fx == pytest.approx(KINECT.fx * cam.width / KINECT.width)
    assert meta["training"]["parameters"] < 5_000_000
    card = (shipped.folder / "MODEL_CARD.md").read_text()
    assert "mononav train-depth" in card and meta["name"] in card


def test_default_compact_estimator_loads_the_shipped_model(shipped, tmp_path):
    from mononav_core.interfaces import Context
    from mononav_depth.compact.estimator import CompactDepthEstimator, CompactParams

    est = CompactDepthEstimator(CompactParams(backend="torch", warmup_runs=0, cache_dir=str(tmp_path)), Context())
    assert est.model_folder.weights_sha256 == SHIPPED_WEIGHTS_SHA256
    cam = est.input_camera
    rng = np.random.default_rng(0)
    depth = est._predict(rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8))
    assert depth.shape == (cam.height, cam.width)
    finite = depth[np.isfinite(depth)]
    assert finite.size == depth.size and finite.min() > 0 and finite.max() <= 15.0
