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


# -- full-size architectures with random weights (speed and numerics do not depend on the values) --
def full_size_depth_anything_v2_small():
    """(model, processor) of Depth Anything V2 Metric Indoor Small's architecture (24.8M parameters),
    randomly initialised: ViT-S/14 DINOv2, DPT neck 48/96/192/384, max depth 20 m (Hypersim)."""
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

    backbone = Dinov2Config(
        image_size=518, patch_size=14, hidden_size=384, num_hidden_layers=12, num_attention_heads=6, mlp_ratio=4,
        out_features=["stage3", "stage6", "stage9", "stage12"], reshape_hidden_states=False,
    )
    config = DepthAnythingConfig(
        backbone_config=backbone, reassemble_hidden_size=384, neck_hidden_sizes=[48, 96, 192, 384],
        fusion_hidden_size=64, head_hidden_size=32, depth_estimation_type="metric", max_depth=20,
    )
    processor = DPTImageProcessorPil(
        size={"height": 518, "width": 518}, keep_aspect_ratio=True, ensure_multiple_of=14, resample=3, do_pad=False,
        image_mean=[0.485, 0.456, 0.406], image_std=[0.229, 0.224, 0.225],
    )
    return DepthAnythingForDepthEstimation(config).eval(), processor


def full_size_zoedepth_n():
    """(model, processor) of ZoeD_N's architecture (BEiT-L/16 at 384, DPT neck 256/512/1024/1024,
    one NYU bin head of 64 bins over 0.001-10 m), randomly initialised."""
    from transformers import BeitConfig, ZoeDepthConfig, ZoeDepthForDepthEstimation
    from transformers.models.zoedepth.image_processing_pil_zoedepth import ZoeDepthImageProcessorPil

    backbone = BeitConfig(
        image_size=384, patch_size=16, hidden_size=1024, num_hidden_layers=24, num_attention_heads=16,
        intermediate_size=4096, out_features=["stage6", "stage12", "stage18", "stage24"],
        reshape_hidden_states=False, add_fpn=False, use_relative_position_bias=True, layer_scale_init_value=0.1,
    )
    config = ZoeDepthConfig(
        backbone_config=backbone, neck_hidden_sizes=[256, 512, 1024, 1024], fusion_hidden_size=256,
        bottleneck_features=256, num_relative_features=32, num_attractors=[16, 8, 4, 1], bin_embedding_dim=128,
        bin_configurations=[{"n_bins": 64, "min_depth": 0.001, "max_depth": 10.0}],
    )
    processor = ZoeDepthImageProcessorPil(size={"height": 384, "width": 512}, ensure_multiple_of=32, keep_aspect_ratio=True)
    return ZoeDepthForDepthEstimation(config).eval(), processor


def save_full_size(family: str, folder: Path, sample_image, seed: int = 0, search_scale: float = 1.0) -> tuple[Path, float, float]:
    """Save a full-size random checkpoint whose depth of ``sample_image`` (HxWx3 uint8) is not
    near-constant; returns (folder, weight std used, CV of that depth). ``search_scale`` < 1
    runs the weight-scale search on a smaller image (ZoeD_N takes a minute a pass on 2 busy
    cores); the bench reports the spread at full size again."""
    import cv2

    model, processor = {"depth-anything": full_size_depth_anything_v2_small, "zoedepth": full_size_zoedepth_n}[family]()
    if search_scale != 1.0:
        h, w = sample_image.shape[:2]
        sample_image = cv2.resize(sample_image, (int(w * search_scale), int(h * search_scale)), interpolation=cv2.INTER_AREA)
        processor = type(processor).from_dict({**processor.to_dict(), "size": {
            "height": int(processor.size["height"] * search_scale) // 32 * 32,
            "width": int(processor.size["width"] * search_scale) // 32 * 32,
        }})
    pixel_values = processor(images=sample_image, return_tensors="pt")["pixel_values"]
    if search_scale != 1.0:
        processor = {"depth-anything": full_size_depth_anything_v2_small, "zoedepth": full_size_zoedepth_n}[family]()[1]
    std, cv = randomise_until_spread(model, pixel_values, seed=seed, start_std=0.02, target_cv=0.05)
    folder = Path(folder)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder, std, cv
