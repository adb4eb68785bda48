"""Tiny randomly initialised ZoeDepth / Depth Anything checkpoints for tests and benchmarks (imports torch).

Saved with ``save_pretrained`` so the estimators load them through their real folder path.
Weights are re-drawn from a seeded normal so the output varies over the image (a freshly
initialised ZoeDepth predicts one constant depth).
"""

from __future__ import annotations

from pathlib import Path


def _randomise(model, seed: int) -> None:
    import torch

    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            if p.dtype.is_floating_point:
                p.copy_(torch.randn(p.shape, generator=gen) * 0.05)


def save_tiny_zoedepth(folder: Path, seed: int = 0, size=(64, 96)) -> Path:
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
    _randomise(model, seed)
    processor = ZoeDepthImageProcessorPil(size={"height": size[0], "width": size[1]}, ensure_multiple_of=32, keep_aspect_ratio=True)
    folder = Path(folder)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


def save_tiny_depth_anything(folder: Path, seed: int = 0, size=(70, 70), max_depth_m: int = 20) -> Path:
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
    _randomise(model, seed)
    processor = DPTImageProcessorPil(
        size={"height": size[0], "width": size[1]}, keep_aspect_ratio=True, ensure_multiple_of=14,
        resample=3, do_pad=False,
    )
    folder = Path(folder)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder
