"""Tiny randomly initialised ZoeDepth / Depth Anything checkpoints for tests and benchmarks (imports torch).

Saved with ``save_pretrained`` so the estimators load them through their real folder path.
Weights are re-drawn from a seeded normal so the output varies over the image (a freshly
initialised ZoeDepth predicts one constant depth).
"""

from __future__ import annotations

from pathlib import Path


def _randomise(model, seed: int, std: float = 0.05) -> None:
    import torch

    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            if p.dtype.is_floating_point:
                p.copy_(torch.randn(p.shape, generator=gen) * std)


def depth_spread(depth, max_depth_m: float | None = None) -> tuple[float, float]:
    """(coefficient of variation across pixels, share of pixels pinned at 0 or ``max_depth_m``).

    A random network often answers one depth everywhere (CV ~1e-4), which would make any
    backend comparison pass; a saturated one (sigmoid head at its ends) hides differences too."""
    import numpy as np

    d = np.asarray(depth, dtype=np.float64).ravel()
    cv = float(d.std() / max(abs(d.mean()), 1e-12))
    top = max_depth_m if max_depth_m else float(d.max())
    pinned = float(np.mean((d < 1e-3 * top) | (d > (1 - 1e-3) * top))) if max_depth_m else 0.0
    return cv, pinned


def randomise_until_spread(model, pixel_values, seed: int = 0, start_std: float = 0.05, target_cv: float = 0.05,
                           max_pinned: float = 0.05, tries: int = 12) -> tuple[float, float]:
    """Re-draw the weights with a growing std until the depth of ``pixel_values`` varies
    (CV >= ``target_cv``) without saturating; returns (std used, CV reached). Raises when no
    std of the ladder gives a usable spread."""
    import torch

    max_depth = getattr(model.config, "max_depth", None) if getattr(model.config, "depth_estimation_type", "") == "metric" else None
    std = start_std
    seen = []
    for _ in range(tries):
        _randomise(model, seed, std)
        with torch.inference_mode():
            depth = model(pixel_values=pixel_values).predicted_depth
        cv, pinned = depth_spread(depth.numpy(), max_depth)
        seen.append(f"std {std:.3g}: cv {cv:.2g}, pinned {pinned:.0%}")
        if cv >= target_cv and pinned <= max_pinned and bool(torch.isfinite(depth).all()):
            return std, cv
        std *= 1.15 if pinned <= max_pinned else 0.93
    raise RuntimeError("no weight scale gave a non-degenerate depth map: " + "; ".join(seen))


def save_tiny_zoedepth(folder: Path, seed: int = 0, size=(64, 96), init_std: float = 0.05) -> Path:
    from transformers import BeitConfig, ZoeDepthConfig, ZoeDepthForDepthEstimation
    from transformers.models.zoedepth.image_processing_pil_zoedepth import ZoeDepthImageProcessorPil

    backbone = BeitConfig(
        image_size=64, patch_size=16, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
        intermediate_size=37, out_features=["stage1", "stage2", "stage3", "stage4"],
        reshape_hidden_states=False, add_fpn=False, use_relative_position_bias=True,
    )
    config = ZoeDepthConfig(
        backbone_config=backbone, neck_hidden_sizes=[8, 16, 32, 64], fusion_hidden_size=16,
        bottleneck_features=16, num_relative_features=8, bin_embedding_dim=16, num_attractors=[4, 2, 2, 1],
        patch_transformer_hidden_size=16, patch_transformer_intermediate_size=16,
        patch_transformer_num_attention_heads=2, num_patch_transformer_layers=1,
        bin_configurations=[{"n_bins": 8, "min_depth": 0.001, "max_depth": 10.0}],
    )
    model = ZoeDepthForDepthEstimation(config).eval()
    _randomise(model, seed, init_std)
    processor = ZoeDepthImageProcessorPil(size={"height": size[0], "width": size[1]}, ensure_multiple_of=32, keep_aspect_ratio=True)
    folder = Path(folder)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


def save_tiny_depth_anything(folder: Path, seed: int = 0, size=(70, 70), max_depth_m: int = 20, init_std: float = 0.05) -> Path:
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

    backbone = Dinov2Config(
        image_size=70, patch_size=14, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
        intermediate_size=37, out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False,
    )
    config = DepthAnythingConfig(
        backbone_config=backbone, reassemble_hidden_size=32, neck_hidden_sizes=[8, 16, 32, 32],
        fusion_hidden_size=16, head_hidden_size=8, depth_estimation_type="metric", max_depth=int(max_depth_m),
    )
    model = DepthAnythingForDepthEstimation(config).eval()
    _randomise(model, seed, init_std)
    processor = DPTImageProcessorPil(
        size={"height": size[0], "width": size[1]}, keep_aspect_ratio=True, ensure_multiple_of=14,
        resample=3, do_pad=False,
    )
    folder = Path(folder)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder
