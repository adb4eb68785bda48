"""``mononav view RUN_OR_DATASET_OR_RRD``: argparse only here (loaded whenever the CLI starts)."""

from __future__ import annotations

from pathlib import Path

MODES = ("auto", "save", "spawn", "serve", "connect")
FLAGS = {"image_scale": "--image-scale", "max_map_points": "--max-map-points", "address": "--address", "mode": "--mode"}


def _params(args):
    from pydantic import ValidationError

    from mononav_core.errors import InputError

    from .settings import RerunParams

    try:
        return RerunParams(mode=args.mode, address=args.address, image_scale=args.image_scale,
                           max_map_points=args.max_map_points)
    except ValidationError as exc:
        err = exc.errors()[0]
        msg = str(err["msg"]).removeprefix("Value error, ")
        key = str(err["loc"][0]) if err["loc"] else msg.split(":", 1)[0]
        msg = msg.split(":", 1)[1].strip() if msg.startswith(key + ":") else msg
        raise InputError(f"{FLAGS.get(key, key)}: {msg}") from None


def check_output(out: Path, overwrite: bool) -> None:
    """The .rrd to write: a file name in a folder that exists and takes files (one line otherwise)."""
    import tempfile

    from mononav_core.errors import InputError

    if out.is_dir():
        raise InputError(f"--output {out}: is a folder; expected an .rrd file name (e.g. {out / 'flight.rrd'})")
    if out.exists() and not overwrite:
        raise InputError(f"--output {out}: exists; choose another --output or pass --overwrite")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"--output {out}: folder {folder} does not exist")
    try:  # a real probe: permission bits say nothing to root, nor about read-only mounts
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".mononav-view-", suffix=".probe"):
            pass
    except OSError as exc:
        raise InputError(f"--output {out}: cannot write in {folder} ({exc.strerror or exc})") from None


def check_recording(rrd: Path, hint: str = "") -> None:
    """An existing .rrd must be one Rerun reads (``rerun rrd verify``), or one line saying so."""
    from mononav_core.errors import InputError

    from .readback import verify

    try:
        with open(rrd, "rb") as f:
            magic = f.read(4)
    except OSError as exc:
        raise InputError(f"{rrd}: cannot read ({exc.strerror or exc})") from None
    why = None
    if magic != b"RRF2":
        why = "no Rerun header"
    else:
        try:
            verify(rrd)
        except RuntimeError as exc:
            lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
            why = f"rerun rrd verify: {lines[-1][-160:]}" if lines else "rerun rrd verify failed"
        except Exception as exc:  # the CLI missing or hanging: cannot tell, say so
            why = f"cannot check it ({type(exc).__name__}: {exc})"
    if why:
        raise InputError(f"{rrd}: not a readable Rerun recording ({why}){hint}")


def _run(args) -> int:
    from mononav_core.errors import InputError

    from .offline import build_recording, is_run_folder
    from .settings import resolve_mode
    from .stream import close_stream, wait_for_ctrl_c

    source = Path(args.source)
    if args.stride < 1:
        raise InputError(f"--stride: expected an integer >= 1, got {args.stride}")
    params = _params(args)
    mode = resolve_mode(params)
    if source.is_file() and source.suffix == ".rrd":  # a recording: check it, open it
        check_recording(source)
        if mode == "connect":
            raise InputError(f"{source}: --mode connect streams a run folder or dataset; open a .rrd with "
                             "--mode spawn or serve (or `rerun FILE`)")
        print(f"{source}: a readable Rerun recording")
        return open_with_rerun(source, mode, params.address) if mode in ("spawn", "serve") else 0
    if not source.is_dir():
        raise InputError(f"{source}: not found (expected a run folder, a MonoNav / TUM dataset folder or an .rrd file)")
    run = is_run_folder(source)
    out, folder = args.output, None
    if out is None and run and (source / "flight.rrd").exists() and not args.rebuild:
        # The live run's own recording has everything (candidates too): open that one (only read).
        own = source / "flight.rrd"
        check_recording(own, "; pass --rebuild to rebuild it from the run folder")
        print(f"{own}: the run's own recording (pass --rebuild to rebuild it from the run folder)")
        if mode in ("spawn", "serve"):
            return open_with_rerun(own, mode, params.address)
        if mode == "save":
            return 0
        # connect: stream a rebuilt copy, written (as every built recording) outside the input
    if out is None:
        # Inputs are read-only (issue 26 item 3): a new runs/<time>-view-<name>/flight.rrd.
        from mononav_core.output_folders import default_output_folder

        folder = default_output_folder(Path.cwd() / "runs", "view", source.resolve().name or "source", [source])
        out = folder / "flight.rrd"
    out = Path(out)
    if folder is None:
        from mononav_core.output_folders import refuse_inside_inputs

        refuse_inside_inputs(out, [source])
    check_output(out, args.overwrite)
    try:
        counts = build_recording(source, out, params, mode, stride=args.stride, map_ply=args.map)
    except BaseException:
        if folder is not None:  # leave no empty output folder behind
            from mononav_core.output_folders import remove_own_outputs

            remove_own_outputs(folder, [out.name], created=True)
        raise
    try:
        print(f"{out}: {counts['frames']} frames, {counts['steps']} steps, {counts['map_points']} map points (mode {mode})")
        if counts.get("served"):
            wait_for_ctrl_c(f"web viewer at {counts['served']}; Ctrl-C to stop")
    finally:
        close_stream(counts.get("stream"))
    return 0


def open_with_rerun(rrd: Path, mode: str, address=None) -> int:
    """Open an existing .rrd with Rerun's own CLI: the native viewer (spawn, left open in its
    own session) or the web viewer served from here, on localhost unless ``address`` names a
    host (serve, until Ctrl-C; the server is ended with its whole process group)."""
    import socket

    from mononav_core.errors import InputError

    from .processes import free_port, port_free, rerun_command, start, stop, wait_for_port
    from .settings import DEFAULT_VIEWER_PORT, has_display, serve_address
    from .stream import wait_for_ctrl_c

    if mode == "spawn":
        if not has_display():
            raise InputError(f"--mode spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); use --mode serve "
                             f"for a browser, or open {rrd} where there is a display")
        start([*rerun_command(), str(rrd)])
        return 0
    host, web_port, given = serve_address(address)
    if not port_free(host, web_port):
        if given:
            raise InputError(f"--address: port {web_port} on {host} is in use; choose another")
        web_port = free_port(host)
    grpc_port = DEFAULT_VIEWER_PORT if port_free(host, DEFAULT_VIEWER_PORT) else free_port(host)
    proc = start([*rerun_command(), str(rrd), "--serve-web", "--bind", host, "--port", str(grpc_port),
                  "--web-viewer-port", str(web_port)])
    try:
        local = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        if not wait_for_port(local, web_port, 30.0, proc):
            raise InputError(f"{rrd}: `rerun --serve-web` did not start (exit {proc.poll()})")
        shown = socket.gethostname() if host in ("0.0.0.0", "::") else ("localhost" if local == "127.0.0.1" else host)
        wait_for_ctrl_c(f"web viewer at http://{shown}:{web_port}/?url=rerun+http://{shown}:{grpc_port}/proxy; Ctrl-C to stop")
    finally:
        stop(proc)
    return 0


def add_view_command(subparsers) -> None:
    p = subparsers.add_parser("view", help="build a Rerun recording (.rrd) from a run folder or a MonoNav / TUM dataset, "
                                           "or check an .rrd, and open it")
    p.add_argument("source", type=Path, metavar="RUN_OR_DATASET_OR_RRD")
    p.add_argument("--output", type=Path, help="the .rrd to write (default: runs/<time>-view-<name>/flight.rrd; "
                                               "never inside the run folder or dataset it reads)")
    p.add_argument("--mode", choices=MODES, default="auto",
                   help="save only, or also spawn / serve / connect a viewer (auto: spawn when there is a display)")
    p.add_argument("--address", help="connect: the viewer's gRPC URL; spawn: its port; serve: the web viewer's "
                                     "PORT or HOST:PORT (default 127.0.0.1:9090)")
    p.add_argument("--stride", type=int, default=1, help="use every N-th frame")
    p.add_argument("--image-scale", dest="image_scale", type=float, default=0.5, help="scale of the logged images (0, 1]")
    p.add_argument("--max-map-points", dest="max_map_points", type=int, default=30000, help="map points logged at most (0: none)")
    p.add_argument("--map", type=Path, metavar="FILE.ply", help="map points to show (default: RUN/map_occupied.ply)")
    p.add_argument("--rebuild", action="store_true", help="build a new recording from the run folder's files even if "
                                                          "the run wrote its own flight.rrd (which stays as it is)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --output")
    p.set_defaults(func=_run)
