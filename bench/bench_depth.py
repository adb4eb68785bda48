"""Per-frame cost of retargeting and of each depth estimator on the CPU, and of each inference backend.

    OMP_NUM_THREADS=1 python bench/bench_depth.py [--repeats N]
    nice -n 10 python bench/bench_depth.py --backends [--family depth-anything|zoedepth|both] [--frames N]
    nice -n 10 python bench/bench_depth.py --startup [--family depth-anything|zoedepth|both] [--skip WORDS]

Retargeting (goal: < 3 ms per 640x480 frame) is compared with the per-frame cv2.undistort +
resize the original pipeline ran, measured here in the same process. Estimators run with the
tiny random checkpoints of the tests (the real checkpoints are timed too when they are in the
local Hugging Face cache; nothing is downloaded).

``--backends`` times the FULL-SIZE architectures (Depth Anything V2 Metric Indoor Small, ZoeD_N)
with random weights drawn so their depth varies over the image (speed and numerics do not
depend on the weight values; none can be downloaded here), on 640x480 demo-flight frames
retargeted to the Kinect camera as in a run, plus synthetic frames. Every backend/precision is
timed in this one process against torch fp32 eager (per-frame median / p90 and the ratio) and
compared with it (max / mean relative difference of the metric depth). The machine's load
average is printed with each figure. Exports go to the normal cache and are reused. A line with
a smaller ``input_size`` is compared with torch fp32 eager *at that same input size* (timed in
the same sweep), never with torch at full size.

``--startup`` measures what a flight pays before its first frame, per backend: each start is a
fresh Python process (``--probe``), first with an empty export cache (cold: the export child
runs) and then with the filled one (warm), and prints the seconds to import, to construct the
estimator (load + export or compile + 1 warm-up), the resident memory after one estimate
(VmRSS) and the process peak (VmHWM), and, for a cold start, the export child's own peak. These
are per-process figures by nature; throughput ratios stay in one process (``--backends``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

from mononav_core.camera import KINECT
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.retarget import Retargeter
from mononav_core.testing.depth import hallway_depth, make_view


def per_call_ms(fn, repeats: int) -> float:
    fn()  # warm caches
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def bench_retarget(repeats: int) -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(480, 640, 3), dtype=np.uint8)
    cam = WOLFWHOOP_WT05
    K_new = KINECT.K

    def original():
        # the original: undistort to a new camera matrix every frame, then resize
        undistorted = cv2.undistort(image, cam.K, cam.distortion, None, K_new)
        return cv2.resize(undistorted, (640, 480))

    baseline = per_call_ms(original, repeats)
    print(f"retarget 640x480 -> Kinect 640x480 (baseline cv2.undistort per frame: {baseline:.2f} ms)")
    for yaws in [(0.0,), (30.0, 0.0, -30.0)]:
        t0 = time.perf_counter()
        r = Retargeter(cam, KINECT, yaws)
        build_ms = (time.perf_counter() - t0) * 1e3
        from mononav_core.types import Frame

        frame = Frame(image, cam, 0.0, np.eye(4))
        ms = per_call_ms(lambda: r.views(frame), repeats)
        per_view = ms / len(yaws)
        print(f"  {len(yaws)} view(s): {ms:.2f} ms/frame ({per_view:.2f} ms/view, goal < 3 ms/view), "
              f"{baseline / per_view:.1f}x faster per view than the baseline; tables built once in {build_ms:.0f} ms")


def bench_oracle(repeats: int) -> None:
    from mononav_depth.oracle import OracleDepth

    view = make_view(KINECT, with_ground_truth=True)
    for noise in ("none", "zoedepth"):
        est = OracleDepth(OracleDepth.Params(noise=noise), Context(seed=1))
        print(f"oracle noise={noise}: {per_call_ms(lambda: est.estimate(view), repeats):.2f} ms/view (640x480)")


def bench_learned(repeats: int) -> None:
    try:
        import torch
    except ImportError:
        print("torch not installed: learned estimators skipped")
        return
    from mononav_depth.depth_anything import DepthAnythingEstimator
    from mononav_depth.tiny_models import save_tiny_depth_anything, save_tiny_zoedepth
    from mononav_depth.zoedepth import ZoeDepthEstimator

    print(f"torch threads: {torch.get_num_threads()}")
    view = make_view(KINECT)
    with tempfile.TemporaryDirectory() as tmp:
        for cls, save, extra in [
            (ZoeDepthEstimator, save_tiny_zoedepth, {"flip_augmentation": False}),
            (ZoeDepthEstimator, save_tiny_zoedepth, {"flip_augmentation": True}),
            (DepthAnythingEstimator, save_tiny_depth_anything, {}),
        ]:
            folder = save(Path(tmp) / f"{cls.__name__}-{len(extra)}")
            t0 = time.perf_counter()
            est = cls(cls.Params(checkpoint=str(folder), device="cpu", warmup_runs=2, **extra), Context())
            load_s = time.perf_counter() - t0
            ms = per_call_ms(lambda: est.estimate(view), repeats)
            print(f"{cls.name} tiny {extra or ''}: {ms:.1f} ms/view on CPU (load + 2 warm-ups {load_s:.1f} s)")
        for cls in (ZoeDepthEstimator, DepthAnythingEstimator):
            hub_id = cls.Params.model_fields["checkpoint"].default
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    import os

                    os.environ["HF_HUB_OFFLINE"] = "1"
                    est = cls(cls.Params(device="cpu", warmup_runs=1), Context())
            except Exception as exc:
                print(f"{cls.name} {hub_id}: not timed ({str(exc)[:90]}...)")
                continue
            ms = per_call_ms(lambda: est.estimate(view), max(1, repeats // 10))
            print(f"{cls.name} {hub_id}: {ms:.0f} ms/view on CPU")


DEMO = Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets" / "mononav-demo-hallway"
BENCH_CHECKPOINTS = Path(tempfile.gettempdir()) / "mononav-bench-full-size"
# (label, params): torch fp32 eager first, the baseline every other line is measured against.
SETTINGS = [
    ("torch fp32 eager", {"backend": "torch"}),
    ("torch fp32 channels-last", {"backend": "torch", "channels_last": True}),
    ("torch fp32 compile", {"backend": "torch", "compile": True}),
    ("torch bf16 autocast", {"backend": "torch", "precision": "bf16"}),
    ("onnxruntime fp32", {"backend": "onnxruntime"}),
    ("onnxruntime int8 (changes output)", {"backend": "onnxruntime", "precision": "int8"}),
    ("openvino fp32", {"backend": "openvino"}),
    ("openvino bf16", {"backend": "openvino", "precision": "bf16"}),
    ("openvino int8 static (changes output)", {"backend": "openvino", "precision": "int8"}),
    # fewer pixels: a different (coarser) computation, so its "rel diff" is a resolution effect,
    # and its speed ratio is against torch fp32 eager at the same small input (timed first)
    ("torch fp32 eager small-input", {"backend": "torch", "family_input": True}),
    ("openvino fp32 small-input", {"backend": "openvino", "family_input": True}),
    ("openvino bf16 small-input", {"backend": "openvino", "precision": "bf16", "family_input": True}),
]
# input_size of the small-input line per family (multiples of the patch rule, ~0.7x each side)
SMALL_INPUT = {"depth-anything": (364, 490), "zoedepth": (288, 384)}


def load_str() -> str:
    import os

    one, five, _ = os.getloadavg()
    return f"load {one:.1f}/{five:.1f} on {os.cpu_count()} cpus"


def bench_frames(n: int) -> list:
    """(name, Kinect 640x480 view image) pairs: demo fish-eye frames retargeted as in a run, and synthetic."""
    from mononav_core.types import Frame

    out = []
    images = sorted((DEMO / "crazyflie-rgb-images").glob("*.jpg"))
    if images:
        r = Retargeter(WOLFWHOOP_WT05, KINECT, (0.0,))
        step = max(1, len(images) // max(1, n))
        for path in images[::step][:n]:
            fisheye = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
            fisheye = cv2.resize(fisheye, (WOLFWHOOP_WT05.width, WOLFWHOOP_WT05.height))
            view = r.views(Frame(fisheye, WOLFWHOOP_WT05, 0.0, np.eye(4)))[0]
            out.append((f"demo:{path.stem}", view.image))
    else:
        print(f"demo frames not found under {DEMO}: synthetic frames only")
    out.append(("synthetic:hallway", make_view(KINECT).image))
    return out


def save_full_size_checkpoint(family: str, folder: Path, image) -> None:
    from mononav_depth.tiny_models import save_full_size

    t0 = time.perf_counter()
    _, std, cv = save_full_size(family, folder, image, search_scale=0.5 if family == "zoedepth" else 1.0)
    print(f"{family}: full-size random checkpoint written to {folder} (weight std {std:.3g}, "
          f"depth cv {cv:.2f}; {time.perf_counter() - t0:.0f} s)")


def bench_backends(families: list[str], n_frames: int, repeats: int, skip: set[str]) -> None:
    import torch

    from mononav_depth.depth_anything import DepthAnythingEstimator
    from mononav_depth.tiny_models import depth_spread
    from mononav_depth.zoedepth import ZoeDepthEstimator

    classes = {"depth-anything": DepthAnythingEstimator, "zoedepth": ZoeDepthEstimator}
    frames = bench_frames(n_frames)
    from mononav_core.types import View

    views = [(name, View(img, KINECT, np.eye(4), 0.0)) for name, img in frames]
    print(f"backends: torch {torch.__version__}, {len(views)} frames ({sum(n.startswith('demo') for n, _ in views)} demo), "
          f"{repeats} timed passes each, threads=2, {load_str()}")
    for family in families:
        cls = classes[family]
        folder = BENCH_CHECKPOINTS / family
        if not (folder / "config.json").exists():
            save_full_size_checkpoint(family, folder, frames[0][1])
        extra = {"flip_augmentation": False} if family == "zoedepth" else {}
        base_ms = None
        small_base_ms = None
        refs = []
        # the baseline again at the end: the shared machine's load drifts during a sweep, so both
        # baseline figures bracket the others
        for label, params in SETTINGS + [("torch fp32 eager (again)", {"backend": "torch"})]:
            if any(word in label for word in skip):
                continue
            params = dict(params)
            small = params.pop("family_input", False)
            if small:
                params["input_size"] = SMALL_INPUT[family]
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    est = cls(cls.Params(checkpoint=str(folder), device="cpu", warmup_runs=1, threads=2, **extra, **params), Context())
            except Exception as exc:  # a backend not installed, bf16 not on this CPU: say so, go on
                print(f"  {family} {label}: skipped ({str(exc).splitlines()[0][:120]})")
                continue
            setup_s = time.perf_counter() - t0
            outs, times = [], []
            for name, view in views:
                for i in range(repeats):
                    t1 = time.perf_counter()
                    d = est.estimate(view).depth_m
                    times.append((time.perf_counter() - t1) * 1e3)
                outs.append(d)
            med, p90 = float(np.median(times)), float(np.percentile(times, 90))
            if base_ms is None:
                base_ms, refs = med, outs
                spreads = ", ".join(f"{n}: cv {depth_spread(o)[0]:.2f}" for (n, _), o in zip(views, outs))
                print(f"  {family} reference spread across pixels ({spreads})")
            demo = [np.abs(o - r) / np.abs(r) for (n, _), o, r in zip(views, outs, refs) if n.startswith("demo")]
            synth = [np.abs(o - r) / np.abs(r) for (n, _), o, r in zip(views, outs, refs) if not n.startswith("demo")]
            rel = lambda rs: f"{max(float(np.nanmax(x)) for x in rs):.1e}/{np.mean([np.nanmean(x) for x in rs]):.1e}" if rs else "-"  # noqa: E731
            shape = "x".join(map(str, est.input_shape[2:]))
            if small and params.get("backend") == "torch" and params.get("precision", "fp32") == "fp32":
                small_base_ms = med
            if small:
                ratio = f"{small_base_ms / med:4.2f}x vs torch fp32 eager at {shape}" if small_base_ms else "(no torch baseline at this size)"
            else:
                ratio = f"{base_ms / med:4.2f}x vs torch fp32 eager"
            print(f"  {family} {label:34s} {shape}: median {med:7.0f} ms  p90 {p90:7.0f} ms  "
                  f"{ratio}  {1e3 / med:4.1f} frames/s  "
                  f"rel diff max/mean demo {rel(demo)} synthetic {rel(synth)}  "
                  f"(setup {setup_s:.0f} s{', exported now' if est.exported_now else ''}; {load_str()})", flush=True)
            est.close()
            del est
    if torch.cuda.is_available():
        print("CUDA present: rerun with --device cuda for the GPU figures")
    else:
        print("CUDA: skipped (no CUDA device on this machine)")


def _status_mb(field: str) -> float:
    for line in open("/proc/self/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return float("nan")


def probe(spec: dict) -> None:
    """One start in this fresh process: import, construct, one estimate; prints one JSON line."""
    t0 = time.perf_counter()
    kind = spec["type"]
    if kind == "compact":
        from mononav_depth.compact.estimator import CompactDepthEstimator as cls
    elif kind == "zoedepth":
        from mononav_depth.zoedepth import ZoeDepthEstimator as cls
    else:
        from mononav_depth.depth_anything import DepthAnythingEstimator as cls
    import_s = time.perf_counter() - t0
    rss_imported = _status_mb("VmRSS")
    t1 = time.perf_counter()
    est = cls(cls.Params(**spec["params"]), Context())
    construct_s = time.perf_counter() - t1
    est.estimate(make_view(est.input_camera))
    export = {}
    if getattr(est, "export_path", None) is not None and est.exported_now:
        export = json.loads((est.export_path.parent / "manifest.json").read_text()).get("export") or {}
    torch_modules = "torch" in sys.modules
    print(json.dumps({
        "import_s": import_s, "construct_s": construct_s, "rss_imported_mb": rss_imported,
        "rss_mb": _status_mb("VmRSS"), "hwm_mb": _status_mb("VmHWM"), "exported_now": bool(getattr(est, "exported_now", False)),
        "backend": getattr(est, "backend", spec["params"].get("backend")), "precision": getattr(est, "precision", None),
        "torch_model_here": getattr(est, "model", None) is not None if kind != "compact" else None,
        "torch_imported": torch_modules, "export": export,
    }))


def run_probe(spec: dict) -> dict:
    """``probe`` in a fresh Python process (its figures are that process's alone)."""
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--probe", json.dumps(spec)],
                          capture_output=True, text=True)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": tail[:160]}
    return json.loads(lines[-1])


def print_startup(label: str, cold: dict, warm: dict) -> None:
    def one(tag, r):
        if "error" in r:
            return f"{tag}: failed ({r['error']})"
        text = (f"{tag}: import {r['import_s']:5.1f} s + construct {r['construct_s']:6.1f} s, "
                f"RSS {r['rss_mb']:6.0f} MB (after imports {r['rss_imported_mb']:4.0f}), peak {r['hwm_mb']:6.0f} MB")
        e = r.get("export") or {}
        if e:
            text += f"; export child {e.get('seconds', 0):.0f} s, peak {e.get('peak_rss_mb', 0):.0f} MB RSS / {e.get('peak_vm_mb', 0):.0f} MB virtual"
        return text
    print(f"  {label:30s} {one('cold', cold)}\n  {'':30s} {one('warm', warm)}", flush=True)


STARTUP_SETTINGS = [
    ("torch fp32", {"backend": "torch"}),
    ("onnxruntime fp32", {"backend": "onnxruntime"}),
    ("openvino fp32", {"backend": "openvino"}),
    ("openvino bf16", {"backend": "openvino", "precision": "bf16"}),
    ("onnxruntime int8 static", {"backend": "onnxruntime", "precision": "int8"}),
    ("openvino int8 static", {"backend": "openvino", "precision": "int8"}),
]


def bench_startup(kinds: list[tuple[str, dict]], skip: set[str]) -> None:
    from mononav_depth.inference_backends import cpu_bf16_report

    print(f"start-up per backend, each start a fresh process, {load_str()}; CPU: {cpu_bf16_report()}")
    for kind, base in kinds:
        for label, params in STARTUP_SETTINGS:
            if any(word in label for word in skip):
                continue
            cache = tempfile.mkdtemp(prefix="bench-startup-")
            spec = {"type": kind, "params": {**base, **params, "cache_dir": cache, "warmup_runs": 1}}
            cold = run_probe(spec)
            warm = run_probe(spec) if "error" not in cold else cold
            print_startup(f"{kind} {label}", cold, warm)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--backends", action="store_true", help="time the inference backends on the full-size architectures")
    ap.add_argument("--family", choices=["depth-anything", "zoedepth", "both"], default="depth-anything")
    ap.add_argument("--frames", type=int, default=3, help="demo frames (plus one synthetic) for --backends")
    ap.add_argument("--small-input", default=None, metavar="HxW",
                    help="input size of the small-input line (multiples of the model's patch rule), e.g. 294x392")
    ap.add_argument("--skip", default="", help="comma-separated words: settings whose label has one are skipped (e.g. compile)")
    ap.add_argument("--startup", action="store_true", help="cold/warm start-up time and resident memory per backend (fresh processes)")
    ap.add_argument("--probe", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.probe:
        probe(json.loads(args.probe))
        return
    if args.small_input:
        try:
            h, w = (int(v) for v in args.small_input.lower().split("x"))
        except ValueError:
            ap.error(f"--small-input: expected HxW such as 294x392, got {args.small_input!r}")
        for family in SMALL_INPUT:
            SMALL_INPUT[family] = (h, w)
    skip = {w for w in args.skip.split(",") if w}
    if args.startup:
        families = ["depth-anything", "zoedepth"] if args.family == "both" else [args.family]
        kinds = []
        for family in families:
            folder = BENCH_CHECKPOINTS / family
            if not (folder / "config.json").exists():
                frames = bench_frames(1)
                save_full_size_checkpoint(family, folder, frames[0][1])
            extra = {"flip_augmentation": False} if family == "zoedepth" else {}
            kinds.append((family, {"checkpoint": str(folder), "device": "cpu", "threads": 2, **extra}))
        bench_startup(kinds, skip)
        return
    if args.backends:
        families = ["depth-anything", "zoedepth"] if args.family == "both" else [args.family]
        bench_backends(families, args.frames, max(1, args.repeats), {w for w in args.skip.split(",") if w})
        return
    bench_retarget(args.repeats)
    bench_oracle(max(3, args.repeats // 3))
    bench_learned(max(3, args.repeats // 6))


if __name__ == "__main__":
    main()
