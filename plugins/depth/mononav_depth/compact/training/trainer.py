"""The training loop of ``mononav train-depth`` (imports torch).

Reproducible and resumable by construction: the weights are initialised from ``train.seed``,
and the batch order and augmentation of step ``s`` of epoch ``e`` are drawn from
``(seed, e, s)`` alone, so a run resumed from its checkpoint takes exactly the batches the
uninterrupted run would have taken. The checkpoint (``checkpoint.pt``: model, optimiser,
schedule, position, best score) is written atomically every ``checkpoint_every_steps`` and at
each epoch end; the model folder (``model/``) holds the weights that validated best.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from mononav_core.atomic import write_bytes_atomic
from mononav_core.errors import ConfigError, InputError

from ..artifact import META_FILE, camera_to_dict, read_model_folder, write_model_folder
from .config import TrainDepthConfig
from .data import PairSet, describe_camera, find_recordings, load_pairs, same_camera, split_recordings
from .losses import LossWeights, depth_loss

__all__ = ["CHECKPOINT_FILE", "TrainResult", "train_depth", "evaluate_pairs", "EVAL_MAX_DEPTH_M"]

CHECKPOINT_FILE = "checkpoint.pt"
CHECKPOINT_FORMAT = "mononav-train-depth/1"
TRAIN_LOG = "train_log.csv"
VAL_LOG = "val_log.csv"
SPLIT_FILE = "split.json"
EVAL_MAX_DEPTH_M = 10.0  # scored as `mononav eval-depth` does (ground truth up to 10 m)
NEAR_M = 2.0
_TRAIN_FIELDS = ["step", "epoch", "lr", "loss", "silog", "l1_log", "gradient", "elapsed_s"]
_VAL_FIELDS = ["epoch", "step", "loss", "delta1", "rel", "rmse_m", "log10", "rel_near", "rel_far", "images"]


@dataclass(frozen=True)
class TrainResult:
    out_dir: Path
    model_dir: Optional[Path]
    steps: int
    best: Optional[dict]
    last_val: Optional[dict]


def _identity(config: TrainDepthConfig, train_names: list[str], val_names: list[str],
              init_sha256: Optional[str]) -> dict:
    """What a checkpoint must agree on to be resumed with this config (max_steps may change)."""
    train = config.train.model_dump()
    train.pop("max_steps", None)
    train.pop("threads", None)
    train["init_from"] = init_sha256  # the starting weights, not where they were read from
    return {"model": config.model.model_dump(), "train": train, "train_recordings": train_names,
            "val_recordings": val_names, "data": {k: v for k, v in config.data.model_dump(mode="json").items() if k != "recordings"}}


def _augment(images: np.ndarray, depths: np.ndarray, rng: np.random.Generator, settings, torch):
    """Batch tensors (B, 3, H, W) in [0, 1] and (B, H, W), with flips and photometric jitter."""
    x = torch.from_numpy(images).permute(0, 3, 1, 2).to(torch.float32) / 255.0
    d = torch.from_numpy(depths)
    b = x.shape[0]
    if settings.flip:
        flip = torch.from_numpy(rng.random(b) < 0.5)
        x[flip] = x[flip].flip(-1)
        d[flip] = d[flip].flip(-1)
    c = settings.color
    if c > 0:
        def u(lo, hi, shape=(b, 1, 1, 1)):
            return torch.from_numpy(rng.uniform(lo, hi, shape).astype(np.float32))

        gray = x.mean(dim=1, keepdim=True)
        x = gray + (x - gray) * u(1 - c, 1 + c)  # saturation
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        x = mean + (x - mean) * u(1 - c, 1 + c)  # contrast
        x = x * u(1 - c, 1 + c) * u(1 - c / 3, 1 + c / 3, (b, 3, 1, 1))  # brightness, tint
        x = x.clamp(0, 1) ** torch.exp(u(-c, c))  # gamma
    if settings.noise > 0:
        sigma = torch.from_numpy(rng.uniform(0, settings.noise, (b, 1, 1, 1)).astype(np.float32))
        gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))
        x = x + sigma * torch.randn(x.shape, generator=gen)
    return x.clamp(0, 1), d


def evaluate_pairs(net, pairs: PairSet, torch, batch_size: int = 32, loss_weights: Optional[LossWeights] = None) -> dict:
    """Mean per-image metrics (delta1, REL, RMSE, log10 over ground truth up to 10 m; REL near
    (< 2 m) and far) and the mean loss, the network in eval mode."""
    net.eval()
    sums = {k: 0.0 for k in ("delta1", "rel", "rmse_m", "log10", "loss")}
    near_sum = far_sum = 0.0
    near_n = far_n = 0
    n = 0
    log_errors = []  # |log(d / g)| of every 7th valid pixel: the error envelope's spread
    with torch.inference_mode():
        for start in range(0, len(pairs), batch_size):
            x = torch.from_numpy(pairs.images[start:start + batch_size]).permute(0, 3, 1, 2).to(torch.float32) / 255.0
            gt = torch.from_numpy(pairs.depths[start:start + batch_size])
            pred = net(x)
            mask = torch.isfinite(gt)
            if loss_weights is not None:
                loss, _ = depth_loss(pred, gt, mask, loss_weights)
                sums["loss"] += float(loss) * x.shape[0]
            p, g = pred.numpy(), gt.numpy()
            for i in range(p.shape[0]):
                valid = np.isfinite(g[i]) & (g[i] > 0) & (g[i] <= EVAL_MAX_DEPTH_M)
                if not valid.any():
                    continue
                d, t = p[i][valid], g[i][valid]
                ratio = np.maximum(d / t, t / d)
                err = np.abs(d - t) / t
                sums["delta1"] += float(np.mean(ratio < 1.25))
                sums["rel"] += float(np.mean(err))
                sums["rmse_m"] += float(np.sqrt(np.mean((d - t) ** 2)))
                sums["log10"] += float(np.mean(np.abs(np.log10(d) - np.log10(t))))
                log_errors.append(np.abs(np.log(np.maximum(d, 1e-6) / t))[::7])
                near = t < NEAR_M
                if near.any():
                    near_sum += float(np.mean(err[near]))
                    near_n += 1
                if (~near).any():
                    far_sum += float(np.mean(err[~near]))
                    far_n += 1
                n += 1
    out = {k: (v / max(n, 1)) for k, v in sums.items()}
    out["loss"] = sums["loss"] / max(len(pairs), 1)
    out["rel_near"] = near_sum / near_n if near_n else math.nan
    out["rel_far"] = far_sum / far_n if far_n else math.nan
    out["images"] = n
    # Normal-equivalent sigma at the 99th percentile (q / 2.576): what the model declares as its
    # error envelope's log_sigma (mononav_core.depth_envelope).
    everything = np.concatenate(log_errors) if log_errors else np.zeros(0)
    out["log_sigma_p99"] = float(np.quantile(everything, 0.99) / 2.576) if everything.size else math.nan
    return out


class _CsvLog:
    def __init__(self, path: Path, fields: list[str], keep_rows_until: Optional[float] = None, key: str = "step"):
        self.path = path
        self.fields = fields
        rows = []
        if path.exists() and keep_rows_until is not None:
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if float(r.get(key) or 0) <= keep_rows_until]
        self.rows = rows
        self._write_all()

    def _write_all(self) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.fields)
        w.writeheader()
        w.writerows(self.rows)
        write_bytes_atomic(self.path, buf.getvalue().encode())

    def add(self, row: dict) -> None:
        self.rows.append({k: row.get(k, "") for k in self.fields})
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.fields).writerow(self.rows[-1])


def _build_teacher(config: TrainDepthConfig, config_dir: Path):
    if config.teacher is None:
        return None
    from mononav_core.config import validate_model
    from mononav_core.interfaces import Context
    from mononav_core.plugins import PluginRegistry

    body = dict(config.teacher)
    name = body.pop("type", None)
    if not name:
        raise ConfigError("teacher.type: name a depth plugin (e.g. depth-anything)")
    registry = PluginRegistry()
    if name not in registry.names("depth"):
        from mononav_core.plugins import unknown_name_message

        raise ConfigError(f"teacher.type: {unknown_name_message('depth', name, registry.names('depth'))}")
    cls = registry.load("depth", name)
    if "input_camera" in cls.Params.model_fields and "input_camera" not in body:
        body["input_camera"] = {**camera_to_dict(config.input_camera), "model": "pinhole"}
    params = validate_model(cls.Params, body, "teacher", config_dir)
    teacher = cls(params, Context(seed=config.train.seed, config_dir=config_dir))
    camera = teacher.input_camera
    if camera is not None and not same_camera(camera.pinhole(), config.input_camera):
        raise ConfigError(f"teacher: its input camera {describe_camera(camera)} is not the model's "
                          f"{describe_camera(config.input_camera)}; leave teacher.input_camera unset")
    return teacher


def train_depth(config: TrainDepthConfig, config_dir: Path, resume: bool = False, command_line: str = "",
                echo=print) -> TrainResult:
    import torch

    from ..network import CompactDepthNet, NetworkConfig, count_parameters
    from .report import model_card, plot_curves, world_seeds

    out = Path(config.output.dir)
    ckpt_path = out / CHECKPOINT_FILE
    if ckpt_path.exists() and not resume:
        raise InputError(f"{out}: holds a training run ({CHECKPOINT_FILE}); pass --resume to continue it or choose another output.dir")
    if resume and not ckpt_path.exists():
        raise InputError(f"--resume: {out} has no {CHECKPOINT_FILE} to resume from")
    t = config.train
    if t.threads:
        torch.set_num_threads(t.threads)

    folders = find_recordings(config.data.recordings)
    train_dirs, val_dirs = split_recordings(folders, config.data.val_fraction, config.data.split_by, t.seed)
    camera = config.input_camera
    teacher = _build_teacher(config, config_dir)
    d = config.data
    echo(f"train-depth: {len(folders)} recordings -> {len(train_dirs)} train, {len(val_dirs)} validation; "
         f"input camera {camera.width}x{camera.height}")
    try:
        train = load_pairs(train_dirs, camera, d.min_depth_m, d.max_depth_m, d.max_frames_per_recording, teacher)
        val = load_pairs(val_dirs, camera, d.min_depth_m, d.max_depth_m, d.max_frames_per_recording, teacher)
    finally:
        if teacher is not None:
            teacher.close()
    if len(train) < t.batch_size:
        raise InputError(f"data: the training split has {len(train)} frames, fewer than train.batch_size {t.batch_size}")
    m = config.model
    net_config = NetworkConfig(tuple(m.encoder_channels), tuple(m.decoder_channels), m.min_depth_m, m.max_depth_m)
    torch.manual_seed(t.seed)
    net = CompactDepthNet(net_config)
    init = _initial_weights(net, t.init_from, camera) if t.init_from is not None else None
    identity = _identity(config, [str(p) for p in train_dirs], [str(p) for p in val_dirs],
                         init.weights_sha256 if init is not None else None)
    # A fine-tuned model has seen every world its start was trained on too.
    inherited = set((init.meta.get("world_seeds") or {}).get("train") or []) if init is not None else set()
    if init is not None:
        echo(f"train-depth: starting from {init.name} ({init.folder}, weights sha256 {init.weights_sha256[:12]}...)")
    steps_per_epoch = len(train) // t.batch_size
    total_steps = steps_per_epoch * t.epochs
    optimizer = torch.optim.AdamW(net.parameters(), lr=t.lr, weight_decay=t.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=t.lr, total_steps=total_steps, pct_start=0.1)
    epoch, step_in_epoch, global_step = 0, 0, 0
    best = None
    if resume:
        state = _read_checkpoint(ckpt_path)
        if state["identity"] != identity:
            differs = sorted(k for k in identity if state["identity"].get(k) != identity[k])
            raise InputError(f"--resume: {ckpt_path} was made with other {', '.join(differs)}; "
                             f"resume with the same config or start a new output.dir")
        from ..artifact import load_state_checked

        load_state_checked(net, state["model"], str(ckpt_path))
        optimizer.load_state_dict(state["optimizer"])
        schedule.load_state_dict(state["schedule"])
        epoch, step_in_epoch, global_step, best = state["epoch"], state["step_in_epoch"], state["global_step"], state["best"]
        echo(f"train-depth: resumed at epoch {epoch + 1}, step {global_step} of {total_steps}")
    out.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(out / SPLIT_FILE, (json.dumps({"train": identity["train_recordings"], "val": identity["val_recordings"],
                                                      "train_frames": len(train), "val_frames": len(val)}, indent=1) + "\n").encode())
    train_log = _CsvLog(out / TRAIN_LOG, _TRAIN_FIELDS, keep_rows_until=global_step if resume else -1)
    val_log = _CsvLog(out / VAL_LOG, _VAL_FIELDS, keep_rows_until=global_step if resume else -1)
    weights = LossWeights(**t.loss.model_dump())
    limit = min(total_steps, t.max_steps) if t.max_steps else total_steps
    echo(f"train-depth: {count_parameters(net)} parameters, {len(train)} train / {len(val)} validation frames, "
         f"{steps_per_epoch} steps per epoch, {limit - global_step} steps to go")

    from tqdm import tqdm

    bar = tqdm(total=limit, initial=global_step, unit="step", dynamic_ncols=True, disable=None)
    started = time.perf_counter()
    last_val = None

    def save_checkpoint() -> None:
        buf = io.BytesIO()
        torch.save({"format": CHECKPOINT_FORMAT, "identity": identity, "model": net.state_dict(),
                    "optimizer": optimizer.state_dict(), "schedule": schedule.state_dict(), "epoch": epoch,
                    "step_in_epoch": step_in_epoch, "global_step": global_step, "best": best}, buf)
        write_bytes_atomic(ckpt_path, buf.getvalue())

    def validate() -> dict:
        nonlocal best
        metrics = evaluate_pairs(net, val, torch, loss_weights=weights)
        val_log.add({"epoch": epoch + 1, "step": global_step, **{k: _fmt(v) for k, v in metrics.items()}})
        if best is None or metrics["rel"] < best["rel"]:
            best = {**metrics, "epoch": epoch + 1, "step": global_step}
            meta = {"name": config.output.name, "training": {
                "command": command_line, "train_recordings": len(train_dirs), "val_recordings": len(val_dirs),
                "train_frames": len(train), "val_frames": len(val), "seed": t.seed, "epoch": epoch + 1, "step": global_step,
                "parameters": count_parameters(net),
                "init_from": None if init is None else {"name": init.name, "weights_sha256": init.weights_sha256}},
                "validation": best,
                # Which worlds the model saw: evaluation claims rest on seeds outside both lists.
                "world_seeds": {"train": sorted(set(world_seeds(train_dirs)) | inherited), "validation": world_seeds(val_dirs)}}
            if math.isfinite(best["log_sigma_p99"]):
                meta["error_envelope"] = {
                    "log_sigma": round(best["log_sigma_p99"], 4),
                    "source": "train-depth validation recordings: normal-equivalent sigma at the 99th percentile "
                              "of |log(d / g)|, ground truth up to 10 m"}
            write_model_folder(out / "model", net, camera, meta,
                               card=model_card(config, meta, train_dirs, val_dirs))
        plot_curves(out / TRAIN_LOG, out / VAL_LOG, out / "curves.png")
        net.train()
        return metrics

    net.train()
    try:
        while global_step < limit:
            order = np.random.default_rng([t.seed, epoch]).permutation(len(train))
            while step_in_epoch < steps_per_epoch and global_step < limit:
                idx = np.sort(order[step_in_epoch * t.batch_size:(step_in_epoch + 1) * t.batch_size])
                rng = np.random.default_rng([t.seed, epoch, step_in_epoch])
                x, target = _augment(train.images[idx], train.depths[idx].copy(), rng, t.augment, torch)
                pred = net(x)
                loss, terms = depth_loss(pred, target, torch.isfinite(target), weights)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                schedule.step()
                step_in_epoch += 1
                global_step += 1
                value = float(loss.detach())
                if not math.isfinite(value):
                    raise InputError(f"train-depth: the loss became {value} at step {global_step}; lower train.lr")
                bar.update(1)
                bar.set_postfix(loss=f"{value:.3f}", val_rel=f"{last_val['rel']:.3f}" if last_val else "-")
                if global_step % t.log_every_steps == 0:
                    train_log.add({"step": global_step, "epoch": epoch + 1, "lr": f"{schedule.get_last_lr()[0]:.3e}",
                                   "loss": f"{value:.5f}", **{k: f"{v:.5f}" for k, v in terms.items()},
                                   "elapsed_s": f"{time.perf_counter() - started:.1f}"})
                if global_step % t.checkpoint_every_steps == 0:
                    save_checkpoint()
            if step_in_epoch >= steps_per_epoch:
                last_val = validate()
                echo(f"train-depth: epoch {epoch + 1}/{t.epochs} step {global_step}: val delta1 {last_val['delta1']:.3f} "
                     f"REL {last_val['rel']:.3f} RMSE {last_val['rmse_m']:.2f} m")
                epoch += 1
                step_in_epoch = 0
                save_checkpoint()
        if last_val is None or val_log.rows and int(val_log.rows[-1]["step"]) != global_step:
            last_val = validate()  # stopped mid-epoch (max_steps): score where it stopped
        save_checkpoint()
    finally:
        bar.close()
    model_dir = out / "model" if (out / "model").exists() else None
    return TrainResult(out, model_dir, global_step, best, last_val)


def _initial_weights(net, folder, camera):
    """Load a model folder's weights into ``net`` (fine-tuning); one line if it is another network."""
    try:
        model = read_model_folder(folder)
    except InputError as exc:
        raise InputError(f"train.init_from: {exc}") from None
    where = f"train.init_from: {model.folder / META_FILE}"
    if model.network != net.config:
        raise InputError(f"{where} holds network {model.network.as_dict()}, not this config's model section "
                         f"{net.config.as_dict()}; set model to the starting model's network")
    if not same_camera(model.input_camera, camera):
        raise InputError(f"{where} sees {describe_camera(model.input_camera)}, not this config's model.input_camera "
                         f"{describe_camera(camera)}")
    net.load_state_dict(model.load_network().state_dict())  # the same network: checked above and by load_network
    return model


def _fmt(v) -> str:
    return f"{v:.5f}" if isinstance(v, float) else str(v)


def _read_checkpoint(path: Path) -> dict:
    import torch

    try:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # a torn or foreign file: whatever torch raises
        raise InputError(f"{path}: unreadable checkpoint ({type(exc).__name__}); it is corrupt or not a train-depth checkpoint") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path}: not a train-depth checkpoint (format {state.get('format') if isinstance(state, dict) else None!r})")
    return state
