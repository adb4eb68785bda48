"""``mononav view RUN_OR_DATASET``: argparse only here (loaded whenever the CLI starts)."""

from __future__ import annotations

from pathlib import Path

MODES = ("auto", "save", "spawn", "serve", "connect")


def _run(args) -> int:
    import os

    from pydantic import ValidationError

    from mononav_core.errors import InputError

    from .offline import build_recording, is_run_folder
    from .settings import RerunParams, resolve_mode

    source = Path(args.source)
    if not source.is_dir():
        raise InputError(f"{source}: not found (expected a run folder or a MonoNav / TUM dataset folder)")
    if args.stride < 1:
        raise InputError(f"--stride: expected an integer >= 1, got {args.stride}")
    try:
        params = RerunParams(mode=args.mode, address=args.address, image_scale=args.image_scale,
                              max_map_points=args.max_map_points)
    except ValidationError as exc:
        err = exc.errors()[0]
        flag = {"image_scale": "--image-scale", "max_map_points": "--max-map-points"}.get(str(err["loc"][0]), str(err["loc"][0]))
        raise InputError(f"{flag}: {err['msg']}") from None
    mode = resolve_mode(params)
    run = is_run_folder(source)
    out = args.output
    if out is None:
        out = source / "flight.rrd" if run else Path.cwd() / f"{source.resolve().name}.rrd"
        if run and out.exists() and not args.rebuild:
            # The live run's own recording has everything (candidates too): open that one.
            print(f"{out}: the run's own recording (pass --rebuild to rebuild it from the run folder)")
            if mode in ("spawn", "serve"):
                return open_with_rerun(out, mode, args.address)
            if mode == "save":
                return 0
            out = source / "flight-view.rrd"  # connect: stream a rebuilt copy
    out = Path(out)
    if out.exists() and not args.overwrite and not (run and args.rebuild and out == source / "flight.rrd"):
        raise InputError(f"{out}: exists; choose another --output or pass --overwrite")
    if not os.access(out.parent if out.parent.exists() else Path.cwd(), os.W_OK):
        raise InputError(f"{out.parent}: not writable; choose another --output")
    counts = build_recording(source, out, params, mode, stride=args.stride, map_ply=args.map)
    print(f"{out}: {counts['frames']} frames, {counts['steps']} steps, {counts['map_points']} map points (mode {mode})")
    if counts.get("served"):
        print(f"web viewer at {counts['served']}; Ctrl-C to stop")
        import time

        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            return 0
    return 0


def open_with_rerun(rrd: Path, mode: str, address=None) -> int:
    """Open an existing .rrd with Rerun's own CLI: the native viewer (spawn, detached) or the
    web viewer served from here (serve, until Ctrl-C)."""
    import os
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "rerun", str(rrd)]
    if mode == "serve":
        cmd[3:3] = ["--web-viewer", *(["--web-viewer-port", str(address)] if address else [])]
        try:
            return subprocess.call(cmd)
        except KeyboardInterrupt:
            return 0
    subprocess.Popen(cmd, start_new_session=True, stdin=subprocess.DEVNULL, env=dict(os.environ))
    return 0


def add_view_command(subparsers) -> None:
    p = subparsers.add_parser("view", help="build a Rerun recording (.rrd) from a run folder or a MonoNav / TUM dataset, and open it")
    p.add_argument("source", type=Path, metavar="RUN_OR_DATASET")
    p.add_argument("--output", type=Path, help="the .rrd to write (default: RUN/flight.rrd, or ./DATASET.rrd)")
    p.add_argument("--mode", choices=MODES, default="auto",
                   help="save only, or also spawn / serve / connect a viewer (auto: spawn when there is a display)")
    p.add_argument("--address", help="connect: the viewer's gRPC URL; serve: the web viewer's port")
    p.add_argument("--stride", type=int, default=1, help="use every N-th frame")
    p.add_argument("--image-scale", dest="image_scale", type=float, default=0.5, help="scale of the logged images (0, 1]")
    p.add_argument("--max-map-points", dest="max_map_points", type=int, default=30000, help="map points logged at most (0: none)")
    p.add_argument("--map", type=Path, metavar="FILE.ply", help="map points to show (default: RUN/map_occupied.ply)")
    p.add_argument("--rebuild", action="store_true", help="rebuild RUN/flight.rrd even if the run wrote one")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --output")
    p.set_defaults(func=_run)
