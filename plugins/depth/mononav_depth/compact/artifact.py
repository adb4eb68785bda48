"""The compact model as a file artefact: a folder with weights, metadata and a model card.

Layout of a model folder::

    model.safetensors   the network's state dict (float32)
    model.json          format tag, network config, input camera, sha256 of the weights,
                        how it was trained (data, seeds, command) and what it measured
    MODEL_CARD.md       the same for people (written by train-depth, kept with the weights)

Loading checks the format, the weights' sha256 against model.json and that the state dict fits
the declared network; each failure is one line naming the file (InputError).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any, Optional

from mononav_core.atomic import write_bytes_atomic
from mononav_core.camera import PinholeCamera
from mononav_core.depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope
from mononav_core.errors import InputError

__all__ = ["FORMAT", "WEIGHTS_FILE", "META_FILE", "CARD_FILE", "shipped_model_dir", "sha256_file",
           "camera_to_dict", "camera_from_meta", "ModelFolder", "read_model_folder", "write_model_folder"]

FORMAT = "mononav-compact-depth/1"
WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"
CARD_FILE = "MODEL_CARD.md"
SHIPPED_NAME = "compact-hallway-v2"


def shipped_model_dir() -> Path:
    """The model folder shipped inside this distribution (package data)."""
    return Path(__file__).resolve().parent.parent / "models" / SHIPPED_NAME


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def camera_to_dict(camera: PinholeCamera) -> dict:
    return {"width": int(camera.width), "height": int(camera.height), "fx": float(camera.fx),
            "fy": float(camera.fy), "cx": float(camera.cx), "cy": float(camera.cy)}


def camera_from_meta(data: Any, where: str) -> PinholeCamera:
    try:
        return PinholeCamera(int(data["width"]), int(data["height"]), float(data["fx"]), float(data["fy"]),
                             float(data["cx"]), float(data["cy"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: input_camera must be {{width, height, fx, fy, cx, cy}} ({exc})") from None


class ModelFolder:
    """A validated model folder: its metadata, network config and input camera."""

    def __init__(self, folder: Path, meta: dict):
        from .network import NetworkConfig

        self.folder = folder
        self.meta = meta
        where = str(folder / META_FILE)
        try:
            self.network = NetworkConfig.from_dict(meta.get("network") or {})
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: network: {exc}") from None
        self.input_camera = camera_from_meta(meta.get("input_camera"), where)
        self.weights_path = folder / WEIGHTS_FILE
        self.weights_sha256 = str(meta.get("weights_sha256", ""))

    @property
    def name(self) -> str:
        return str(self.meta.get("name") or self.folder.name)

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        """The envelope model.json declares (``error_envelope``: log_sigma and, optionally, a
        near-field law and the command that measured it); the network's output range either way.
        A model that declares none gets the core's ZoeD_N-like assumption, and says so."""
        lo, hi = float(self.network.min_depth_m), float(self.network.max_depth_m)
        declared = self.meta.get("error_envelope")
        where = str(self.folder / META_FILE)
        if declared is None:
            return dataclasses.replace(UNDECLARED_ENVELOPE, min_depth_m=lo, max_depth_m=hi,
                                       source=f"{where} declares no error_envelope: {UNDECLARED_ENVELOPE.source}")
        if not isinstance(declared, dict):
            raise InputError(f"{where}: error_envelope must be a mapping, got {type(declared).__name__}")
        known = {"log_sigma", "near_knee_m", "near_exponent", "near_max_factor", "source"}
        extra = sorted(set(declared) - known)
        if extra:
            raise InputError(f"{where}: error_envelope: unknown key {extra[0]!r} (expected {sorted(known)})")
        try:
            return DepthErrorEnvelope(min_depth_m=lo, max_depth_m=hi, **{"source": where, **declared})
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: error_envelope: {exc}") from None

    def load_network(self):
        """The CompactDepthNet with these weights, in eval mode (imports torch)."""
        from safetensors.torch import load_file

        from .network import CompactDepthNet

        try:
            state = load_file(str(self.weights_path))
        except Exception as exc:  # safetensors raises its own SafetensorError, OSError or ValueError
            raise InputError(f"{self.weights_path}: unreadable weights ({type(exc).__name__}: {_first_line(exc)})") from None
        net = CompactDepthNet(self.network)
        load_state_checked(net, state, str(self.weights_path))
        return net.eval()


def load_state_checked(net, state: dict, where: str) -> None:
    """Load a state dict, with one line for missing / unexpected keys or a shape mismatch."""
    own = net.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise InputError(
            f"{where}: weights do not fit the declared network ({len(missing)} missing, {len(unexpected)} unexpected "
            f"tensors, e.g. {(missing or unexpected)[0]!r}); the checkpoint was made for another architecture"
        )
    for name, tensor in own.items():
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise InputError(
                f"{where}: tensor {name!r} has shape {tuple(state[name].shape)}, the declared network needs "
                f"{tuple(tensor.shape)}; the checkpoint was made for another architecture"
            )
    net.load_state_dict(state)


def read_model_folder(path, check_hash: bool = True) -> ModelFolder:
    """Open a model folder (or its model.json / model.safetensors); InputError naming what is wrong."""
    path = Path(path).expanduser()
    folder = path.parent if path.is_file() else path
    if not folder.is_dir():
        raise InputError(f"compact depth model {path} does not exist; expected a folder with {META_FILE} and {WEIGHTS_FILE}")
    meta_path = folder / META_FILE
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise InputError(f"{folder}: no {META_FILE}; a compact model folder holds {META_FILE} and {WEIGHTS_FILE} "
                         f"(train-depth writes it as OUT/model)") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{meta_path}: unreadable ({type(exc).__name__}: {_first_line(exc)})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise InputError(f"{meta_path}: format {found!r} is not {FORMAT!r}")
    model = ModelFolder(folder, meta)
    if not model.weights_path.is_file():
        raise InputError(f"{folder}: no {WEIGHTS_FILE}")
    if check_hash:
        actual = sha256_file(model.weights_path)
        if actual != model.weights_sha256:
            raise InputError(
                f"{model.weights_path}: sha256 {actual[:16]}... does not match {META_FILE}'s "
                f"{model.weights_sha256[:16] or '(none)'}...; the weights are corrupt or were replaced"
            )
    return model


def write_model_folder(folder: Path, net, input_camera: PinholeCamera, extra_meta: Optional[dict] = None,
                       card: Optional[str] = None) -> ModelFolder:
    """Write weights + model.json (+ card) atomically file by file; returns the folder read back."""
    from safetensors.torch import save

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().to("cpu").contiguous() for k, v in net.state_dict().items()}
    blob = save(state)
    write_bytes_atomic(folder / WEIGHTS_FILE, blob)
    meta = {
        "format": FORMAT,
        "network": net.config.as_dict(),
        "input_camera": camera_to_dict(input_camera),
        "weights_sha256": hashlib.sha256(blob).hexdigest(),
        **(extra_meta or {}),
    }
    write_bytes_atomic(folder / META_FILE, (json.dumps(meta, indent=1, sort_keys=True) + "\n").encode())
    if card is not None:
        write_bytes_atomic(folder / CARD_FILE, card.encode())
    return read_model_folder(folder)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:160] if text else type(exc).__name__
