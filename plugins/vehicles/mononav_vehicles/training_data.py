"""``mononav record-training-data``: image / exact-depth pairs from many simulated worlds.

For each world (family x seed) the simulated camera is placed at seeded poses in the world's
free space and one recording folder ``DIR/<family>-seed<NNNN>/`` is written in the MonoNav
layout with the project's own writer: the raw camera frame and its pose, intrinsics.json,
``kinect-rgb-images/`` (the frame retargeted into the view camera by the run pipeline's
:class:`~mononav_core.retarget.Retargeter`) and ``kinect-depth-images/`` (exact z-depth
rendered in that view camera at that pose, 0 = no depth), so ``mononav train-depth`` reads
it like any recording with depth.

World seeds 0-999 only: every seed from 1000 up is held out for evaluation. A world folder
appears only once complete (written under ``DIR/.partial/`` and renamed), so a second run
over the same DIR skips what is done, and a reader of DIR's recordings never sees a half world.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from mononav_core.atomic import write_text_atomic
from mononav_core.camera import KINECT, PinholeCamera, camera_from_spec
from mononav_core.errors import InputError
from mononav_core.geometry import make_transform, rotation_x, rotation_y, rotation_z

HELD_OUT_SEED_START = 1000  # seeds >= this are for evaluation only (docs/training.md)
MANIFEST = "manifest.json"
WORLD_INFO = "world.json"
PARTIAL_DIR = ".partial"  # worlds being written: DIR/.partial/<name>/, renamed to DIR/<name>/ when complete
DEFAULT_SEEDS = "0-199"
DEFAULT_FRAMES_PER_WORLD = 100
ARTIFACT_MODES = ("on", "off", "mixed")

# Pose distribution (docs/training.md): mostly what flight sees, some of everything.
CLEARANCE_M = 0.15  # no camera closer than this to any surface
HEIGHT_RANGE_M = (0.25, 1.3)
ALONG_CORRIDOR_PROBABILITY = 0.8
ALONG_CORRIDOR_SPREAD_DEG = 70.0
TILT_DEG = 8.0  # roll and pitch, each uniform in +-TILT_DEG
_HEADING_RAYS = 72  # horizontal rays that find the corridor's direction at a point


def world_folder_name(family: str, seed: int) -> str:
    return f"{family}-seed{int(seed):04d}"


# -- argument parsing (each mistake: one line naming the argument) ---------------------------------


def parse_seeds(text: str) -> list[int]:
    """``0-199``, ``5``, ``0-9,20-29`` -> sorted unique seeds; refuses the held-out ones."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise InputError(f"--seeds: expected seeds like 0-199 or 0,5,10-19, got {text!r}") from None
        if a < 0 or b < a:
            raise InputError(f"--seeds: {part!r} is not a range of non-negative seeds (first <= last)")
        seeds.update(range(a, b + 1))
    held_out = sorted(s for s in seeds if s >= HELD_OUT_SEED_START)
    if held_out:
        raise InputError(f"--seeds: world seeds from {HELD_OUT_SEED_START} up are held out for evaluation; training "
                         f"data uses seeds 0-{HELD_OUT_SEED_START - 1} (got {held_out[0]})")
    return sorted(seeds)


def parse_families(text: str) -> list[str]:
    from .sim.params import WORLD_FAMILIES

    if text.strip() == "all":
        return list(WORLD_FAMILIES)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in WORLD_FAMILIES]
    if unknown or not names:
        raise InputError(f"--families: unknown family {unknown[0] if unknown else text!r}; expected 'all' or a comma "
                         f"list of {', '.join(WORLD_FAMILIES)}")
    return list(dict.fromkeys(names))


def parse_view_camera(text: Optional[str]) -> PinholeCamera:
    """The same spec as the ``retarget.camera`` key: a named camera or a camera mapping (JSON)."""
    if text is None:
        return KINECT
    spec = text.strip()
    if spec.startswith("{"):
        try:
            spec = json.loads(spec)
        except json.JSONDecodeError as exc:
            raise InputError(f"--view-camera: not a JSON camera mapping ({exc.msg} at character {exc.pos})") from None
    try:
        camera = camera_from_spec(spec, "--view-camera")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if type(camera) is not PinholeCamera and getattr(camera, "model", "pinhole") != "pinhole":
        raise InputError(f"--view-camera: the view camera must be a pinhole camera (as retarget.camera), got {camera.model}")
    return camera.pinhole()


def parse_positive_int(text: str, name: str) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a positive whole number, got {text!r}") from None
    if value < 1:
        raise InputError(f"{name}: expected a positive whole number, got {value}")
    return value


# -- poses -----------------------------------------------------------------------------------------


def _T_world_body(position_m, yaw_rad: float, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """FLU body: yaw about z, then pitch about y, then roll about x."""
    R = rotation_z(yaw_rad) @ rotation_y(pitch_rad) @ rotation_x(roll_rad)
    return make_transform(R, np.asarray(position_m, dtype=np.float64))


def sample_poses(scene, count: int, rng: np.random.Generator, clearance_m: float = CLEARANCE_M,
                 height_range_m=HEIGHT_RANGE_M, name: str = "world") -> list[np.ndarray]:
    """``count`` body poses (4x4 T_world_body) in the free space of ``scene`` (a WorldScene).

    Positions: uniform over the world's bounds and heights, kept when at least ``clearance_m``
    from every surface and enclosed by the world (the scene's free-space test). Headings: with
    probability 0.8 along the corridor (the longer way of the longest horizontal free ray at the
    point, or the opposite way when that is open too) plus a triangular +-70 deg, else any; roll and pitch +-8 deg.
    """
    lo, hi = (b.astype(np.float64) for b in scene.world.bounds_m)
    angles = np.linspace(0.0, 2 * np.pi, _HEADING_RAYS, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    poses: list[np.ndarray] = []
    tries = 0
    while len(poses) < count:
        if tries > 200 * count + 2000:
            raise InputError(f"{name}: found only {len(poses)} of {count} camera poses at least {clearance_m} m from "
                             f"every surface between heights {height_range_m[0]}-{height_range_m[1]} m")
        batch = 256
        tries += batch
        p = np.column_stack([rng.uniform(lo[0], hi[0], batch), rng.uniform(lo[1], hi[1], batch),
                             rng.uniform(height_range_m[0], height_range_m[1], batch)])
        near = scene.distance(p) >= clearance_m
        for point in p[near]:
            if len(poses) >= count:
                break
            if scene.free_space_problem(point, clearance_m) is not None:
                continue
            rays = np.hstack([np.tile(point, (_HEADING_RAYS, 1)), directions]).astype(np.float32)
            reach = scene.cast_depth(rays)
            if rng.random() < ALONG_CORRIDOR_PROBABILITY:
                k = int(np.argmax(reach))
                opposite = (k + _HEADING_RAYS // 2) % _HEADING_RAYS
                if reach[opposite] > 2.0 and rng.random() < 0.5:
                    k = opposite  # a corridor goes both ways
                # triangular: mostly near the corridor's axis, as flight looks, never past +-70 deg
                yaw = angles[k] + math.radians(rng.triangular(-ALONG_CORRIDOR_SPREAD_DEG, 0.0, ALONG_CORRIDOR_SPREAD_DEG))
            else:
                yaw = rng.uniform(-np.pi, np.pi)
            tilt = math.radians(TILT_DEG)
            poses.append(_T_world_body(point, yaw, rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt)))
    return poses


# -- one world -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorldJob:
    family: str
    seed: int
    artifacts: bool

    @property
    def name(self) -> str:
        return world_folder_name(self.family, self.seed)


def artifacts_for(mode: str, family: str, seed: int) -> bool:
    """Whether a world's frames get the camera artifacts; ``mixed``: half the worlds, alternating
    with the seed (and the family, so every family has both)."""
    from .sim.params import WORLD_FAMILIES

    if mode == "mixed":
        return (seed + WORLD_FAMILIES.index(family)) % 2 == 0
    return mode == "on"


def world_params(sim_params, job: WorldJob):
    """The simulator params of one world: the config's, with the family, seed and artifacts set."""
    from .sim.params import ArtifactParams

    world = sim_params.world.model_copy(update={"family": job.family, "seed": job.seed})
    artifacts = sim_params.camera.artifacts if job.artifacts else ArtifactParams(noise_std=0.0)
    camera = sim_params.camera.model_copy(update={"artifacts": artifacts})
    return sim_params.model_copy(update={"world": world, "camera": camera})


def world_simulator(sim_params, job: WorldJob):
    """The simulator of one world. Its camera artifacts are seeded by (seed, family), not by the
    seed alone as in a flight, so the families of one seed do not share their blobs and glitches."""
    from mononav_core.interfaces import Context

    from .sim import SimVehicle
    from .sim.artifacts import AnalogArtifacts

    params = world_params(sim_params, job)
    sim = SimVehicle(params, Context(seed=job.seed))
    artifacts_seed = int(np.random.SeedSequence([job.seed, zlib.crc32(job.family.encode("utf-8"))]).generate_state(1)[0])
    sim.artifacts = AnalogArtifacts(params.camera.artifacts, artifacts_seed)
    return sim


def record_world(sim_params, job: WorldJob, out_dir: Path, frames: int, view_camera: PinholeCamera,
                 interpolation: str = "linear", views_pitch_deg: float = 0.0, jpeg_quality: int = 95) -> dict:
    """Write one world's recording to ``out_dir/<name>`` (via ``out_dir/.partial/<name>``); its summary."""
    from mononav_core.datasets.mononav import MonoNavWriter
    from mononav_core.retarget import Retargeter
    from mononav_core.types import Frame

    from .sim.worlds import randomized_shape

    t0 = time.perf_counter()
    sim = world_simulator(sim_params, job)
    params = sim.params
    final = out_dir / job.name
    partial = out_dir / PARTIAL_DIR / job.name
    if partial.exists():
        shutil.rmtree(partial)  # an interrupted earlier attempt
    retargeter = Retargeter(sim.camera, view_camera, (0.0,), views_pitch_deg, interpolation)
    uncovered = ~retargeter.valid_mask(0)
    rng = np.random.default_rng([job.seed, zlib.crc32(job.family.encode("utf-8")), 0x7DA7A])
    poses = sample_poses(sim.scene, frames, rng, name=job.name)
    writer = MonoNavWriter(partial, jpeg_quality)
    writer.write_intrinsics(sim.camera)
    for index, T_world_body in enumerate(poses):
        T_world_camera = T_world_body @ sim.T_body_camera
        image = sim.render_frame(T_world_camera, index)
        writer.write_frame(index, image, T_world_camera)
        # Exactly the run pipeline's path: Retargeter.views, then ground truth rendered at the view's pose.
        view = retargeter.views(Frame(image, sim.camera, index * 0.1, T_world_camera, index))[0]
        depth = sim.render_depth(view.camera, T_world_camera @ view.T_camera_view)
        depth[uncovered] = np.nan  # black in the image: no depth there either
        writer.write_kinect(index, view.image, depth, view_camera)
    look = params.world.appearance
    shape = randomized_shape(params.world, look.seed if look.seed is not None else job.seed) if (
        look.randomize and look.shapes) else params.world
    info = {
        "family": job.family,
        "seed": job.seed,
        "frames": frames,
        "artifacts": job.artifacts,
        "randomized": look.randomize,
        "width_m": shape.width_m,
        "height_m": shape.height_m,
        "appearance": sim.appearance.as_dict(),
        "view_camera": view_camera.to_dict(),
        "seconds": round(time.perf_counter() - t0, 3),
    }
    write_text_atomic(partial / WORLD_INFO, json.dumps(info, indent=1) + "\n")
    partial.rename(final)
    return info


def _record_world_task(args):
    return record_world(*args)


# -- the command -----------------------------------------------------------------------------------


def _check_out_dir(out: Path) -> None:
    from mononav_core.datasets.mononav import is_mononav_folder

    resolved = out.expanduser().resolve()
    for folder in (resolved, *resolved.parents):
        if is_mononav_folder(folder):
            raise InputError(f"--out {out}: inside the recording {folder}; inputs are never written to, choose a folder outside it")
    if resolved.is_file():
        raise InputError(f"--out {out}: is a file; expected a folder")
    if resolved.is_dir() and any(resolved.iterdir()) and not (resolved / MANIFEST).is_file():
        raise InputError(f"--out {out}: a non-empty folder without {MANIFEST}; give a new folder or one this command wrote")


def _settings(sim_params, frames: int, view_camera: PinholeCamera, artifacts: str, retarget, jpeg_quality: int) -> dict:
    """What every world of one DIR must share (checked on resume)."""
    return {
        "frames_per_world": frames,
        "view_camera": view_camera.to_dict(),
        "artifacts": artifacts,
        "randomized": sim_params.world.appearance.randomize,
        "shapes": sim_params.world.appearance.shapes,
        "interpolation": retarget.interpolation,
        "views_pitch_deg": retarget.views_pitch_deg,
        "jpeg_quality": jpeg_quality,
        "vehicle": sim_params.model_dump(mode="json", exclude={"world": {"family", "seed"}}),
    }


def _git_commit() -> Optional[str]:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _command_line(args) -> str:
    """The command that (re)writes this DIR, from the parsed arguments."""
    words = ["mononav", "record-training-data", str(args.config), "--out", str(args.out), "--seeds", args.seeds,
             "--families", args.families, "--frames-per-world", str(args.frames_per_world), "--artifacts", args.artifacts,
             "--workers", str(args.workers), "--jpeg-quality", str(args.jpeg_quality)]
    if args.view_camera is not None:
        words += ["--view-camera", args.view_camera]
    for override in args.overrides:
        words += ["--set", override]
    return " ".join(shlex.quote(w) for w in words)


def _mononav_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mononav")
    except PackageNotFoundError:
        return "unknown"


def _exit_with_parent(parent_pid: int, period_s: float = 1.0) -> None:
    """Worker initializer: end this worker when the command that started it is gone (killed by
    SIGTERM or SIGKILL, it cannot shut its pool down; the spawned workers would wait forever)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(period_s)
        os._exit(0)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def run_record_training_data(args) -> int:
    from mononav_core.config import load_config

    from .sim import SimVehicle

    seeds = parse_seeds(args.seeds)
    families = parse_families(args.families)
    frames = parse_positive_int(args.frames_per_world, "--frames-per-world")
    workers = parse_positive_int(args.workers, "--workers")
    jpeg_quality = parse_positive_int(args.jpeg_quality, "--jpeg-quality")
    if jpeg_quality > 100:
        raise InputError(f"--jpeg-quality: expected 1-100, got {jpeg_quality}")
    view_camera = parse_view_camera(args.view_camera)
    if args.artifacts not in ARTIFACT_MODES:
        raise InputError(f"--artifacts: expected one of {', '.join(ARTIFACT_MODES)}, got {args.artifacts!r}")
    out = Path(args.out)
    _check_out_dir(out)
    config = load_config(args.config, args.registry, args.overrides)
    vehicle = config.components["vehicle"]
    if not issubclass(vehicle.cls, SimVehicle):
        raise InputError(f"{config.source}: vehicle.type: {vehicle.name!r}; record-training-data renders the simulator (sim)")
    sim_params = vehicle.params
    if sim_params.world.mesh_path is not None:
        raise InputError(f"{config.source}: vehicle.world.mesh_path is set; record-training-data draws the procedural families")

    settings = _settings(sim_params, frames, view_camera, args.artifacts, config.retarget, jpeg_quality)
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    manifest = {"worlds": {}}
    if manifest_path.is_file():
        try:
            manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{manifest_path}: unreadable ({exc}); give a new --out") from None
        differ = sorted(k for k, v in settings.items() if manifest.get("settings", {}).get(k) != v)
        if differ:
            raise InputError(f"--out {out}: written with other settings ({', '.join(differ)}); resume with the same "
                             "config and arguments, or give a new folder")
    manifest.update(
        settings=settings,
        families=sorted(set(manifest.get("families", [])) | set(families)),
        seeds=sorted(set(manifest.get("seeds", [])) | set(seeds)),
        frames_per_world=frames,
        view_camera=view_camera.to_dict(),
        randomized=settings["randomized"],
        artifacts=args.artifacts,
        held_out_seeds=f"{HELD_OUT_SEED_START} and up (never written here)",
        command=_command_line(args),
        config=str(config.source),
        mononav_version=_mononav_version(),
        commit=_git_commit(),
    )
    manifest.setdefault("worlds", {})

    jobs = [WorldJob(f, s, artifacts_for(args.artifacts, f, s)) for f in families for s in seeds]
    todo = [j for j in jobs if not (out / j.name).is_dir()]
    print(f"record-training-data: {len(jobs)} worlds ({len(jobs) - len(todo)} already complete), {frames} frames each, "
          f"view camera {view_camera.width}x{view_camera.height}, randomised: {settings['randomized']}, "
          f"artifacts: {args.artifacts}, workers: {workers}", flush=True)

    def save_manifest():
        write_text_atomic(manifest_path, json.dumps(manifest, indent=1) + "\n")

    save_manifest()
    t0 = time.perf_counter()
    done_frames = 0
    task_args = [(sim_params, j, out, frames, view_camera, config.retarget.interpolation, config.retarget.views_pitch_deg,
                  jpeg_quality) for j in todo]

    def finished(k: int, info: dict):
        nonlocal done_frames
        done_frames += info["frames"]
        name = world_folder_name(info["family"], info["seed"])
        manifest["worlds"][name] = {"artifacts": info["artifacts"], "frames": info["frames"]}
        save_manifest()
        rate = done_frames / max(time.perf_counter() - t0, 1e-9)
        print(f"[{k}/{len(todo)}] {name}: {info['frames']} frames in {info['seconds']:.1f} s ({rate:.1f} frames/s overall)",
              flush=True)

    if workers == 1 or len(todo) <= 1:
        for k, a in enumerate(task_args, start=1):
            finished(k, record_world(*a))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: Open3D's scene and thread pools are not fork-safe
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_exit_with_parent, initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(_record_world_task, a) for a in task_args]
            for k, future in enumerate(as_completed(futures), start=1):
                finished(k, future.result())
    elapsed = time.perf_counter() - t0
    try:
        (out / PARTIAL_DIR).rmdir()  # only when empty: every world finished
    except OSError:
        pass
    print(f"wrote {len(todo)} worlds, {done_frames} frames in {elapsed:.1f} s"
          + (f" ({done_frames / elapsed:.1f} frames/s)" if done_frames else "") + f" to {out}")
    return 0


def add_command(subparsers, registry) -> None:
    from mononav_core.cli import add_config_arguments

    p = subparsers.add_parser(
        "record-training-data",
        help="write image / exact-depth pairs from many simulator worlds (MonoNav layout) for train-depth",
        description="For each world (family x seed) the simulated camera is placed at seeded poses in the world's free "
        "space; each world becomes a MonoNav recording DIR/<family>-seed<NNNN>/ with the raw frame, its pose, the frame "
        "retargeted into the view camera (kinect-rgb-images/) and exact depth there (kinect-depth-images/). World seeds "
        "0-999 only (1000 up are held out for evaluation); complete worlds are skipped on a second run.",
    )
    add_config_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the recordings (resumable)")
    p.add_argument("--seeds", default=DEFAULT_SEEDS, metavar="A-B[,C]",
                   help=f"world seeds, 0-{HELD_OUT_SEED_START - 1} only (default {DEFAULT_SEEDS})")
    p.add_argument("--families", default="all", metavar="all|a,b", help="world families (default all)")
    p.add_argument("--frames-per-world", default=str(DEFAULT_FRAMES_PER_WORLD), metavar="N",
                   help=f"camera poses per world (default {DEFAULT_FRAMES_PER_WORLD})")
    p.add_argument("--view-camera", default=None, metavar="SPEC",
                   help="camera of kinect-rgb/-depth, as retarget.camera: a name or a JSON mapping (default kinect)")
    p.add_argument("--artifacts", default="mixed", metavar="on|off|mixed",
                   help="the config's camera artifacts on every world, none, or on half the worlds (default mixed)")
    p.add_argument("--workers", default="1", metavar="N", help="worlds recorded in parallel processes (default 1)")
    p.add_argument("--jpeg-quality", default="95", metavar="Q",
                   help="JPEG quality of the raw and view images, 1-100 (default 95, the recorder's; ~90 KB per raw frame)")
    # The registry the CLI built (it honours --disable-plugin), handed to plugin commands by the hook.
    p.set_defaults(func=run_record_training_data, registry=registry)
