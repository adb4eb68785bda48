"""What a training run shows people: the curves (PNG) and the model card (Markdown)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

from mononav_core.atomic import atomic_path

__all__ = ["plot_curves", "model_card", "world_seeds"]

_SEED = re.compile(r"seed[-_]?(\d+)", re.IGNORECASE)


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def plot_curves(train_csv: Path, val_csv: Path, png: Path) -> None:
    """Training loss against step; validation REL and delta1 against step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train, val = _read(train_csv), _read(val_csv)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    if train:
        a.plot([float(r["step"]) for r in train], [float(r["loss"]) for r in train], lw=0.8, label="train loss")
    if val:
        a.plot([float(r["step"]) for r in val], [float(r["loss"]) for r in val], "o-", label="validation loss")
        steps = [float(r["step"]) for r in val]
        b.plot(steps, [float(r["rel"]) for r in val], "o-", color="tab:red", label="REL")
        b.plot(steps, [float(r["delta1"]) for r in val], "s-", color="tab:green", label="delta1")
        b.axhline(0.15, color="tab:red", ls=":", lw=0.8, label="REL goal 0.15")
        b.axhline(0.85, color="tab:green", ls=":", lw=0.8, label="delta1 goal 0.85")
    a.set_xlabel("step")
    a.set_ylabel("loss")
    a.legend(fontsize=8)
    b.set_xlabel("step")
    b.set_ylim(0, 1)
    b.set_title("validation (held-out recordings, depth <= 10 m)", fontsize=9)
    b.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def world_seeds(folders) -> list[int]:
    """The world seeds named in recording folders (``...seedNNNN...``), sorted, once each."""
    return sorted({int(m.group(1)) for f in folders for m in [_SEED.search(Path(f).name)] if m})


def _seeds(folders) -> str:
    seeds = world_seeds(folders)
    if not seeds:
        return "-"
    return f"{len(seeds)} seeds in {seeds[0]}-{seeds[-1]}"


def _families(folders) -> str:
    names = sorted({_SEED.sub("", Path(f).name).strip("-_") for f in folders})
    return ", ".join(names) if names else "-"


def _stopped(config) -> str:
    return f" (stopped at step {config.train.max_steps}: train.max_steps)" if config.train.max_steps else ""


def _initialised(training: dict) -> str:
    init = training.get("init_from")
    if not init:
        return "Initial weights: random (from the seed).\n"
    return f"Initial weights: {init['name']} (fine-tuned; weights sha256 {init['weights_sha256']}).\n"


def model_card(config, meta: dict, train_dirs, val_dirs) -> str:
    cam = config.input_camera
    v = meta["validation"]
    tr = meta["training"]
    return f"""# {meta['name']}: compact metric depth network

Written by `mononav train-depth`; the figures below are on the validation recordings, which
the training never saw (split by {config.data.split_by}, not by frame).

## Network
CompactDepthNet (plugins/depth/mononav_depth/compact/network.py): {tr['parameters']} parameters,
encoder channels {list(config.model.encoder_channels)}, decoder channels {list(config.model.decoder_channels)},
depth head bounded to [{config.model.min_depth_m}, {config.model.max_depth_m}] m.
Input camera: {cam.width}x{cam.height}, fx={cam.fx:g}, fy={cam.fy:g}, cx={cam.cx:g}, cy={cam.cy:g}
(views are retargeted into it with `retarget.camera: auto`).

## Data
- Training: {len(train_dirs)} recordings, {tr['train_frames']} frames; world {_seeds(train_dirs)};
  families: {_families(train_dirs)}.
- Validation: {len(val_dirs)} recordings, {tr['val_frames']} frames; world {_seeds(val_dirs)}.
- Ground truth supervised within [{config.data.min_depth_m}, {config.data.max_depth_m}] m.

## Training
Seed {config.train.seed}; {config.train.epochs} epochs of batch {config.train.batch_size}{_stopped(config)}, AdamW, one-cycle learning
rate peaking at {config.train.lr}; losses: silog x{config.train.loss.silog}, L1(log) x{config.train.loss.l1_log},
gradient matching x{config.train.loss.gradient}; best validation at epoch {tr['epoch']} (step {tr['step']}).
{_initialised(tr)}
Command: `{tr['command'] or 'mononav train-depth CONFIG'}`

## Validation (ground truth up to 10 m, mean over {v['images']} images)
| delta1 | REL | RMSE (m) | log10 | REL < 2 m | REL >= 2 m |
|---|---|---|---|---|---|
| {v['delta1']:.3f} | {v['rel']:.3f} | {v['rmse_m']:.3f} | {v['log10']:.3f} | {v['rel_near']:.3f} | {v['rel_far']:.3f} |

For comparison, the MonoNav paper's ZoeDepth (ZoeD_N) on its hallway: delta1 0.62, REL 0.48, RMSE 1.05 m.
"""
