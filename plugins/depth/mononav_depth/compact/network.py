"""CompactDepthNet: a small U-Net that maps one RGB image to metric depth (imports torch).

Shape of the network (why each piece is there):
- an encoder of five stride-2 stages (3x3 conv + BN + ReLU pairs), so a 120x160 image ends at
  4x5 cells: the receptive field covers the whole view, which monocular metric depth needs
  (the floor / ceiling vanishing lines set the scale);
- a global context vector (mean over the deepest features, as in the "image-level features" of
  ASPP / DeepLabv3 and ZoeDepth's global bins) added back everywhere at the bottleneck, so the
  scale of the whole scene is one decision;
- a decoder that upsamples bilinearly and concatenates the encoder's skip at each scale (U-Net,
  Ronneberger et al. 2015), ending at full resolution;
- a bounded log-depth head: ``d = d_min * (d_max / d_min) ** sigmoid(x)``, so every output is a
  finite, positive distance inside the range the training data covers.

Input: ``(B, 3, H, W)`` float32 RGB in [0, 1]; the ImageNet mean/std normalisation is inside the
network so that every backend (torch, ONNX Runtime, OpenVINO) is fed the same simple tensor.
The input is padded (replicate) to a multiple of 32 inside ``forward`` and the output cropped, so
any input size works and exports with static shapes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["NetworkConfig", "CompactDepthNet", "count_parameters"]

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of a CompactDepthNet; saved in the model card so a checkpoint rebuilds it."""

    encoder_channels: tuple[int, ...] = (24, 32, 64, 96, 160)
    decoder_channels: tuple[int, ...] = (96, 64, 32, 24, 16)
    min_depth_m: float = 0.1
    max_depth_m: float = 15.0

    def __post_init__(self):
        if len(self.encoder_channels) != 5 or len(self.decoder_channels) != 5:
            raise ValueError("encoder_channels and decoder_channels need 5 entries each (one per stride-2 stage)")
        if any(int(c) <= 0 for c in (*self.encoder_channels, *self.decoder_channels)):
            raise ValueError("channel counts must be positive")
        if not (0 < self.min_depth_m < self.max_depth_m and math.isfinite(self.max_depth_m)):
            raise ValueError(f"need 0 < min_depth_m < max_depth_m < inf, got {self.min_depth_m}, {self.max_depth_m}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        d["decoder_channels"] = list(self.decoder_channels)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> "NetworkConfig":
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown network keys {sorted(unknown)}; expected {sorted(known)}")
        d = dict(data)
        for key in ("encoder_channels", "decoder_channels"):
            if key in d:
                d[key] = tuple(int(c) for c in d[key])
        return cls(**d)


def _conv_bn_relu(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class _Down(nn.Sequential):
    """One encoder stage: halve the resolution, then refine."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__(_conv_bn_relu(c_in, c_out, stride=2), _conv_bn_relu(c_out, c_out))


class _Up(nn.Module):
    """One decoder stage: upsample x2, concatenate the skip, two convolutions."""

    def __init__(self, c_in: int, c_skip: int, c_out: int):
        super().__init__()
        self.fuse = nn.Sequential(_conv_bn_relu(c_in + c_skip, c_out), _conv_bn_relu(c_out, c_out))

    def forward(self, x: torch.Tensor, skip: torch.Tensor | None, size: tuple[int, int]) -> torch.Tensor:
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        if skip is not None:
            x = torch.cat([x, skip], dim=1)
        return self.fuse(x)


class CompactDepthNet(nn.Module):
    """RGB in [0, 1] -> metric depth in metres, (B, 3, H, W) -> (B, H, W)."""

    STRIDE = 32

    def __init__(self, config: NetworkConfig | None = None):
        super().__init__()
        self.config = config or NetworkConfig()
        enc = self.config.encoder_channels
        dec = self.config.decoder_channels
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        chans = (3, *enc)
        self.down = nn.ModuleList(_Down(chans[i], chans[i + 1]) for i in range(5))
        self.context = nn.Sequential(nn.Linear(enc[-1], enc[-1]), nn.ReLU(inplace=True))
        # Skips at 1/16, 1/8, 1/4, 1/2 and none at full resolution (the raw image adds only noise).
        skips = (enc[3], enc[2], enc[1], enc[0], 0)
        ins = (enc[-1], *dec[:-1])
        self.up = nn.ModuleList(_Up(ins[i], skips[i], dec[i]) for i in range(5))
        self.head = nn.Conv2d(dec[-1], 1, 3, padding=1)
        self.log_min = math.log(self.config.min_depth_m)
        self.log_span = math.log(self.config.max_depth_m) - self.log_min

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        h, w = int(pixel_values.shape[-2]), int(pixel_values.shape[-1])
        ph, pw = (-h) % self.STRIDE, (-w) % self.STRIDE
        x = (pixel_values - self.mean) / self.std
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        feats = []
        for stage in self.down:
            x = stage(x)
            feats.append(x)
        context = self.context(x.mean(dim=(2, 3)))
        x = x + context[:, :, None, None]
        sizes = [f.shape[-2:] for f in feats[:-1]][::-1] + [(h + ph, w + pw)]
        skips = feats[:-1][::-1] + [None]
        for stage, skip, size in zip(self.up, skips, sizes):
            x = stage(x, skip, (int(size[0]), int(size[1])))
        logit = self.head(x)[:, 0, :h, :w]
        return torch.exp(self.log_min + self.log_span * torch.sigmoid(logit))


def count_parameters(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))
