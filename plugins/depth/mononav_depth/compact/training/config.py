"""The train-depth config: what to learn from, the network, the optimisation, the outputs.

A YAML file validated like a run config (unknown keys are errors; relative paths resolve
against the file's folder; ``--set a.b=VALUE`` overrides). ``configs/train-depth.yaml`` is the
config of the shipped model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, PositiveInt, field_validator

from mononav_core.camera import CameraSpec
from mononav_core.config import ConfigPath, apply_overrides, load_yaml, validate_model
from mononav_core.errors import ConfigError

from ...common import resolve_input_camera, validate_camera_spec

__all__ = ["TrainDepthConfig", "load_train_config"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class DataSettings(_Strict):
    recordings: list[ConfigPath] = Field(
        ..., min_length=1,
        description="Recording folders (MonoNav layout with kinect-depth-images, TUM RGB-D, or anything the "
        "core's readers take), or folders of them (e.g. the --out of `mononav record-training-data`).",
    )
    val_fraction: float = Field(0.1, gt=0, lt=1, description="Share of recording groups held out for validation.")
    split_by: str = Field(
        "seed", description="Group recordings for the split: 'seed' (all recordings of one world seed, from "
        "'seedNNNN' in their names, go to the same side) or 'recording'."
    )
    max_frames_per_recording: Optional[PositiveInt] = Field(None, description="Use at most this many frames of each recording (evenly spaced).")
    min_depth_m: float = Field(0.1, gt=0, description="Ground truth nearer than this is not supervised.")
    max_depth_m: float = Field(12.0, gt=0, description="Ground truth farther than this is not supervised.")

    @field_validator("split_by")
    @classmethod
    def _split(cls, v: str) -> str:
        if v not in ("seed", "recording"):
            raise ValueError(f"expected 'seed' or 'recording', got {v!r}")
        return v


class ModelSettings(_Strict):
    input_camera: Annotated[CameraSpec, AfterValidator(validate_camera_spec)] = Field(
        {"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5, "model": "pinhole"},
        description="The camera the network sees: the Kinect's field of view at 160x120 by default.",
    )
    encoder_channels: list[PositiveInt] = Field([24, 32, 64, 96, 160], min_length=5, max_length=5)
    decoder_channels: list[PositiveInt] = Field([96, 64, 32, 24, 16], min_length=5, max_length=5)
    min_depth_m: float = Field(0.1, gt=0, description="Smallest depth the head can output.")
    max_depth_m: float = Field(15.0, gt=0, description="Largest depth the head can output.")


class LossSettings(_Strict):
    silog: float = Field(1.0, ge=0)
    l1_log: float = Field(1.0, ge=0)
    gradient: float = Field(0.5, ge=0)


class AugmentSettings(_Strict):
    flip: bool = Field(True, description="Mirror image and depth left-right (the pinhole stays centred).")
    color: float = Field(0.3, ge=0, le=1, description="Strength of brightness / contrast / saturation / gamma / tint jitter.")
    noise: float = Field(0.02, ge=0, le=0.5, description="Std of additive pixel noise (fraction of full scale).")


class TrainSettings(_Strict):
    epochs: PositiveInt = 10
    batch_size: PositiveInt = 16
    lr: float = Field(2e-3, gt=0, description="Peak learning rate of the one-cycle schedule (AdamW).")
    weight_decay: float = Field(1e-4, ge=0)
    seed: int = Field(0, description="Seeds the weights, the batch order and the augmentation: the same seed reproduces a run.")
    threads: int = Field(0, ge=0, description="torch threads (0: all cores).")
    checkpoint_every_steps: PositiveInt = Field(200, description="Write the resumable checkpoint this often (and at each epoch end).")
    log_every_steps: PositiveInt = 20
    max_steps: Optional[PositiveInt] = Field(None, description="Stop after this many steps in all (a short or timed run).")
    init_from: Optional[ConfigPath] = Field(
        None, description="A model folder (train-depth's OUT/model, or a shipped one) whose weights start this run "
        "instead of random ones: fine-tuning. Its network and input camera must be this config's model section.",
    )
    loss: LossSettings = LossSettings()
    augment: AugmentSettings = AugmentSettings()


class OutputSettings(_Strict):
    dir: ConfigPath = Field(Path("runs/train-depth"), description="Training folder: checkpoint, logs, curves and model/.")
    name: str = Field("compact-depth", min_length=1, description="Name written into the model card.")


class TrainDepthConfig(_Strict):
    data: DataSettings
    model: ModelSettings = ModelSettings()
    train: TrainSettings = TrainSettings()
    teacher: Optional[dict[str, Any]] = Field(
        None, description="A depth section ({type: depth-anything, checkpoint: ...}) that labels recordings without depth."
    )
    output: OutputSettings = OutputSettings()

    @property
    def input_camera(self):
        return resolve_input_camera(self.model.input_camera, "model.input_camera")


def load_train_config(path, overrides: Optional[list[str]] = None) -> TrainDepthConfig:
    path = Path(path)
    data = load_yaml(path)
    try:
        data = apply_overrides(data, overrides or [])
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a train-depth config is a mapping with data, model, train, teacher, output")
    config = validate_model(TrainDepthConfig, data, str(path), path.resolve().parent)
    m = config.model
    if not m.min_depth_m < m.max_depth_m:
        raise ConfigError(f"{path}: model.min_depth_m ({m.min_depth_m}) must be below model.max_depth_m ({m.max_depth_m})")
    if config.data.max_depth_m > m.max_depth_m:
        raise ConfigError(f"{path}: data.max_depth_m ({config.data.max_depth_m}) exceeds what the network can output "
                          f"(model.max_depth_m {m.max_depth_m})")
    return config
