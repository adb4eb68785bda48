"""Analog video-link artifacts: pixel noise, discoloured blobs, overexposure, line glitches.

The paper attributes phantom obstacles to the analog FPV feed (noise, colour blotches,
overexposure). Each frame's artifacts come from an RNG seeded by (seed, frame index), so a
frame looks the same whenever it is rendered.
"""

from __future__ import annotations

import numpy as np

from .params import ArtifactParams


class AnalogArtifacts:
    def __init__(self, params: ArtifactParams, seed: int):
        self.p = params
        self.seed = int(seed)
        self._noise_bank: np.ndarray | None = None

    def _noise(self, rng: np.random.Generator, shape) -> np.ndarray:
        """Gaussian noise of ``shape`` scaled by ``noise_std``: a random window into a bank drawn
        (and scaled: the same float32 products as scaling each window) once, since drawing ~1M
        normals per frame would cost more than rendering the frame."""
        size = int(np.prod(shape))
        if self._noise_bank is None or len(self._noise_bank) < 2 * size:
            bank_rng = np.random.default_rng([self.seed, 0xB0A7])
            self._noise_bank = bank_rng.standard_normal(2 * size + 1, dtype=np.float32)
            self._noise_bank *= np.float32(self.p.noise_std)
        start = int(rng.integers(0, len(self._noise_bank) - size))
        return self._noise_bank[start : start + size].reshape(shape)

    @property
    def active(self) -> bool:
        p = self.p
        return bool(p.noise_std > 0 or p.blobs_per_frame > 0 or p.overexposure_probability > 0 or p.line_glitch_probability > 0)

    def apply(self, image: np.ndarray, frame_index: int) -> np.ndarray:
        """A degraded copy of an HxWx3 uint8 image."""
        if not self.active:
            return image
        p = self.p
        rng = np.random.default_rng([self.seed, 0xA7A106, int(frame_index)])
        h, w = image.shape[:2]
        img = image.astype(np.float32)
        if rng.random() < p.overexposure_probability:
            # Auto-exposure overshoot: gain, then the bright end clips to white.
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
            # Analog colour errors are mostly saturated magenta/green/cyan smears.
            color = np.array([[255, 0, 255], [0, 255, 80], [0, 220, 255], [255, 60, 0]], np.float32)[rng.integers(4)]
            img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - alpha) + color * alpha
        if rng.random() < p.line_glitch_probability:
            y0 = int(rng.integers(0, h))
            y1 = min(h, y0 + int(rng.integers(4, max(5, h // 8))))
            img[y0:y1] = np.roll(img[y0:y1], int(rng.integers(-w // 6, w // 6)), axis=1)
        if p.noise_std > 0:
            img += self._noise(rng, img.shape)
        # In place, in the order (x + noise) + 0.5, clip, truncate: the same bytes, fewer passes.
        img += np.float32(0.5)
        np.clip(img, 0, 255, out=img)
        return img.astype(np.uint8)
