"""Losses for metric depth regression, all on log depth over valid ground-truth pixels.

- Scale-invariant log loss (Eigen, Puhrsch & Fergus, NeurIPS 2014, eq. 4), in the form of BTS
  (Lee et al. 2019) and AdaBins (Bhat et al. 2021): ``10 * sqrt(mean(g^2) - lambda mean(g)^2)``,
  ``g = log d_hat - log d``, ``lambda = 0.85``: mostly scale-invariant, with 15 % of the scale
  term left so that metric scale is learned too.
- L1 on log depth: pins the absolute scale that the silog term leaves soft.
- Multi-scale gradient matching (Li & Snavely, MegaDepth, CVPR 2018, eq. 4): the gradient of the
  log-depth residual, at 4 scales, so that edges and planes are sharp and flat.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["LossWeights", "silog_loss", "l1_log_loss", "gradient_matching_loss", "depth_loss"]

SILOG_LAMBDA = 0.85
GRADIENT_SCALES = 4


@dataclass(frozen=True)
class LossWeights:
    silog: float = 1.0
    l1_log: float = 1.0
    gradient: float = 0.5


def _log_residual(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    safe = torch.where(mask, target, torch.ones_like(target))
    return torch.where(mask, torch.log(pred) - torch.log(safe), torch.zeros_like(pred))


def silog_loss(pred, target, mask, lam: float = SILOG_LAMBDA) -> torch.Tensor:
    """Per image, then the batch mean; images without valid pixels contribute nothing."""
    g = _log_residual(pred, target, mask)
    n = mask.flatten(1).sum(1).clamp(min=1)
    mean = g.flatten(1).sum(1) / n
    mean_sq = (g * g).flatten(1).sum(1) / n
    per_image = torch.sqrt((mean_sq - lam * mean * mean).clamp(min=1e-8)) * 10.0
    has = mask.flatten(1).any(1)
    return (per_image * has).sum() / has.sum().clamp(min=1)


def l1_log_loss(pred, target, mask) -> torch.Tensor:
    g = _log_residual(pred, target, mask)
    return g.abs().sum() / mask.sum().clamp(min=1)


def gradient_matching_loss(pred, target, mask, scales: int = GRADIENT_SCALES) -> torch.Tensor:
    r = _log_residual(pred, target, mask)
    m = mask.to(r.dtype)
    total = r.new_zeros(())
    for k in range(scales):
        step = 2 ** k
        rs, ms = r[:, ::step, ::step], m[:, ::step, ::step]
        gx = (rs[:, :, 1:] - rs[:, :, :-1]).abs() * ms[:, :, 1:] * ms[:, :, :-1]
        gy = (rs[:, 1:, :] - rs[:, :-1, :]).abs() * ms[:, 1:, :] * ms[:, :-1, :]
        total = total + (gx.sum() + gy.sum()) / ms.sum().clamp(min=1)
    return total / scales


def depth_loss(pred, target, mask, weights: LossWeights) -> tuple[torch.Tensor, dict]:
    """(total, {term: value}) for a batch: pred and target (B, H, W) metres, mask (B, H, W) bool."""
    terms = {}
    total = pred.new_zeros(())
    for name, fn in (("silog", silog_loss), ("l1_log", l1_log_loss), ("gradient", gradient_matching_loss)):
        w = getattr(weights, name)
        if w:
            value = fn(pred, target, mask)
            terms[name] = float(value.detach())
            total = total + w * value
    return total, terms
