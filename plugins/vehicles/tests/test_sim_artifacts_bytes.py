"""The analog artifacts' in-place arithmetic (pre-scaled noise bank) gives the bytes of the
straightforward formula it replaced, for every kind of artifact."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_vehicles.sim.artifacts import AnalogArtifacts
from mononav_vehicles.sim.params import ArtifactParams


def reference(params: ArtifactParams, seed: int, image: np.ndarray, frame_index: int) -> np.ndarray:
    """AnalogArtifacts.apply as first written: a new array per step, the noise scaled per frame."""
    p = params
    rng = np.random.default_rng([seed, 0xA7A106, int(frame_index)])
    h, w = image.shape[:2]
    img = image.astype(np.float32)
    if rng.random() < p.overexposure_probability:
        img = img * rng.uniform(1.0 + 0.5 * (p.overexposure_gain - 1.0), p.overexposure_gain) + 20.0
    for _ in range(rng.poisson(p.blobs_per_frame)):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        rx = rng.uniform(*p.blob_radius_px)
        ry = rx * rng.uniform(0.4, 1.0)
        x0, x1 = int(max(0, cx - rx)), int(min(w, cx + rx + 1))
        y0, y1 = int(max(0, cy - ry)), int(min(h, cy + ry + 1))
        if x1 <= x0 or y1 <= y0:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1]
        r2 = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2
        alpha = (np.clip(1.0 - r2, 0, 1) ** 0.5 * rng.uniform(0.5, 0.9))[..., None]
        color = np.array([[255, 0, 255], [0, 255, 80], [0, 220, 255], [255, 60, 0]], np.float32)[rng.integers(4)]
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - alpha) + color * alpha
    if rng.random() < p.line_glitch_probability:
        y0 = int(rng.integers(0, h))
        y1 = min(h, y0 + int(rng.integers(4, max(5, h // 8))))
        img[y0:y1] = np.roll(img[y0:y1], int(rng.integers(-w // 6, w // 6)), axis=1)
    if p.noise_std > 0:
        size = img.size
        bank = np.random.default_rng([seed, 0xB0A7]).standard_normal(2 * size + 1, dtype=np.float32)
        start = int(rng.integers(0, len(bank) - size))
        img += np.float32(p.noise_std) * bank[start : start + size].reshape(img.shape)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("params", [
    ArtifactParams(),  # the default: mild pixel noise only
    ArtifactParams(noise_std=6.0, blobs_per_frame=3.0, overexposure_probability=0.5, line_glitch_probability=0.5),
    ArtifactParams(noise_std=0.0, blobs_per_frame=2.0, overexposure_probability=1.0),
])
def test_artifacts_give_the_reference_bytes(params):
    rng = np.random.default_rng(1)
    artifacts = AnalogArtifacts(params, seed=3)
    for frame_index in range(12):
        image = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
        image[:20] = 255  # saturated rows: the clip at 255 matters
        image[-20:] = 0
        got = artifacts.apply(image, frame_index)
        np.testing.assert_array_equal(got, reference(params, 3, image, frame_index))
        assert got.dtype == np.uint8 and got is not image
