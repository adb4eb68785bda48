"""Every shell command shown in README.md and docs/*.md runs as written (issue 26).

The commands are the lines of the fenced ```bash / ```sh / ```shell / ```console blocks (in a
console block, the lines after ``$ ``). Each runs with bash in a scratch copy of the repository
root (``<tmp>/work/main``: configs/ and benchmarks/ copied, so ``runs/`` and every file a command
writes land in the scratch folder; everything else linked read-only) with HOME in the scratch
folder, no display and no Ray address. ``../shared`` is a read-only copy of the demo dataset when
this checkout has one (``/work/shared`` beside it), else the commands that need it skip saying so.

Three explicit tables, keyed by the exact command line (trailing ``# comment`` removed), say what
happens to a line other than "run it, expect exit 0":

- ``NOT_RUN``: needs hardware, a display, a network or many minutes; each with its reason.
- ``CONCRETE``: a synopsis line (placeholders such as RUN, DATASET, IMAGES..., NAME, ``[--opt]``)
  and the concrete commands run for it; ``{run}``, ``{dataset}``, ``{images}`` are filled in here.
- ``EXPECT``: a command whose documented result is not exit 0, with its exit status and a
  substring of its output.

A key that no longer matches a line in the docs fails ``test_every_table_key_is_a_documented_command``,
so a changed command cannot silently lose its special case. Commands that fly an episode,
reconstruct, replay or build a run are marked ``slow`` (still part of the default full run).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SHELL_TAGS = {"bash", "sh", "shell", "console"}
INDENTED = "<indented>"  # the tag blocks() gives an indented code block
INDENTED_COMMAND = re.compile(r"^((\S+=\S+ )*(mononav|python3?|pip|ray|\S+\.py)( |$)|[A-Z_][A-Z0-9_]*=)")
SHARED_DATASET = REPO.parent / "shared" / "datasets" / "mononav-demo-hallway"
COMMAND_TIMEOUT_S = 1200

# -- the tables ------------------------------------------------------------------------------------

NOT_RUN = {
    "pip install -r requirements-dev.txt":
        "network: installs from PyPI into the current environment (.ci/run runs it on a fresh machine)",
    "python -m pytest -n 2":
        "the whole test suite, of which this test is part (.ci/run runs it)",
    'python -m pytest -m "not slow" -n 2 -q':
        "the test suite's fast subset, of which this test is part",
    "python -m mypy":
        "the strict type check, which .ci/run runs before the tests and tests/test_types.py runs on the core",
    "python -m pytest plugins/planners/tests -q -n 2":
        "a part of this test suite (the full run covers it)",
    "mononav train-depth configs/train-depth.yaml":
        "many minutes, and needs the recordings of docs/training.md in runs/ (tests/test_training*.py "
        "and plugins/depth/tests train a small network end to end)",
    "mononav bench benchmarks/standard.yaml --out runs/bench":
        "many minutes: the standard suite is hundreds of episodes on Ray (tests/test_bench_run.py "
        "flies a small suite through the same command)",
    "mononav run configs/crazyflie.yaml":
        "hardware: a Crazyflie 2.1 with a Crazyradio and the camera's video receiver "
        "(plugins/vehicles/tests/test_crazyflie_*.py fly the vehicle against a fake radio link)",
    "mononav run configs/default.yaml --set run.max_time_s=12 --viewer rerun:spawn":
        "a display: opens the native Rerun viewer",
    "mononav run configs/default.yaml --set run.max_time_s=12 --viewer rerun:connect":
        "a running Rerun viewer to stream to",
    "mononav view DATASET --map map_occupied.ply --stride 2 --mode spawn":
        "a display: opens the native Rerun viewer",
    "OMP_NUM_THREADS=1 python bench/bench_planners.py":
        "a benchmark: minutes of timing on an otherwise idle machine (bench/ is not a test)",
    "mononav reconstruct /tmp/hall --output /tmp/hall-mv":
        "minutes: reconstructs all 91 frames of the demo flight (75-97 s on 2 shared cores, the doc's own "
        "figure); README's reconstruct and replay lines run the same commands on a run's first frames here",
    "mononav replay /tmp/hall-mv --use-recorded-depth":
        "minutes: replays all 91 frames over the reconstruction above (drawing each step and the MP4)",
    "mononav replay /tmp/hall --map /tmp/hall-mv/map --set planner.min_clearance_m=0.3 --no-draw":
        "minutes: needs the 91-frame reconstruction above first",
    "mononav reconstruct flight --use-recorded-depth":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and reconstructs them)",
    "mononav replay flight --no-video --output flight-replay":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and replays them)",
    "mononav reconstruct flight --depth-topic none --output flight-multiview":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and reconstructs them)",
}

# Reasons shared by many lines of docs/results.md, docs/perception.md and the bench/ scripts.
SUITE_RUN = ("many minutes: a benchmark suite of 60-300 episodes (the record of how a table in the docs was made; "
             "tests/test_bench_run.py flies small suites through the same command, and the docs-commands synopsis "
             "line flies benchmarks/smoke.yaml)")
BENCH_SCRIPT = ("a benchmark: minutes of timing on an otherwise idle machine (bench/ is not a test; its ratios are "
                "against a baseline in the same process)")
NOT_RUN.update({
    # docs/benchmarks.md
    "mononav bench benchmarks/standard.yaml --out runs/bench-standard": SUITE_RUN,
    "mononav bench benchmarks/standard.yaml --out runs/bench-standard --resume":
        "many minutes: resumes the standard suite above after a Ctrl-C (tests/test_bench_run.py interrupts and "
        "resumes a small suite)",
    "ray start --head --num-cpus 8": "a Ray cluster of several machines (network)",
    "ray start --address HEAD_IP:6379 --num-cpus 8": "a Ray cluster of several machines (network; HEAD_IP is the head's address)",
    "mononav bench benchmarks/standard.yaml --address auto --out runs/bench-standard":
        "a Ray cluster of several machines, and many minutes (tests/test_bench_run.py joins a local cluster)",
    "OMP_NUM_THREADS=1 python bench/bench_bench.py --episodes 8 --max-time-s 15": BENCH_SCRIPT,
    # docs/mavlink.md
    "mononav run configs/mavlink.yaml":
        "real time for minutes: the stand-in flies on the wall clock (28-109 s of flight as the doc says, and "
        "under a test suite's load it ends `stopped` on the blind-flight watchdog, the doc's safe ending); "
        "plugins/vehicles/tests/test_mavlink_run.py flies configs/mavlink.yaml against the stand-in to the goal",
    "mononav run configs/mavlink.yaml --set vehicle.standin.flavour=px4":
        "real time, as the line above (plugins/vehicles/tests/test_mavlink_run.py flies this PX4 flavour)",
    "python -m mononav_vehicles.mavlink.camera_check 0 --seconds 10 --out latency-check":
        "hardware: a camera at device index 0 pointed at the terminal",
    "Tools/autotest/sim_vehicle.py -v ArduCopter -w --out udp:127.0.0.1:14551":
        "ArduPilot's SITL, another project's simulator (not installed here)",
    "mononav run configs/mavlink.yaml --set vehicle.standin=null --set vehicle.connection=udpin:127.0.0.1:14551 "
    "--set vehicle.autopilot=ardupilot --set vehicle.height_m=1.0":
        "ArduPilot's SITL running (the line above)",
    "python -m mononav_vehicles.mavlink.standin --flavour px4 --listen 127.0.0.1:14560":
        "a second terminal: the stand-in serves until Ctrl-C while the next line flies against it "
        "(plugins/vehicles/tests/test_mavlink_*.py start a stand-in and connect the vehicle to it)",
    "mononav run configs/mavlink.yaml --set vehicle.standin=null --set vehicle.connection=udpout:127.0.0.1:14560":
        "the stand-in of the line above running in another terminal; real time",
    "python -m pytest plugins/vehicles/tests/test_mavlink_*.py -q": "a part of this test suite (the full run covers it)",
    # docs/multiview.md
    "python -m pytest plugins/depth/tests/test_multiview_parts.py plugins/depth/tests/test_multiview_estimator.py "
    "plugins/depth/tests/test_multiview_contract.py -q": "a part of this test suite (the full run covers it)",
    "python bench/bench_multiview.py": BENCH_SCRIPT,
    "python bench/bench_multiview.py --pose-errors": BENCH_SCRIPT,
    "mononav reconstruct ../shared/datasets/mononav-demo-hallway --output /tmp/demo_mv2 --no-derived --set retarget.camera=auto":
        "minutes: reconstructs all 91 frames of the demo flight with multiview (the README's reconstruct line runs "
        "the same estimator on a run's first frames here)",
    "python bench/bench_multiview.py --map-slice /tmp/demo_mv2 --dataset ../shared/datasets/mononav-demo-hallway":
        "needs the 91-frame reconstruction of the line above; a benchmark figure",
    # docs/perception.md, docs/training.md
    "python bench/fit_depth_envelope.py configs/sim-compact.yaml --seeds 1000 1001":
        "minutes: flies two held-out worlds and fits the error envelope (a measurement, bench/)",
    "python bench/bench_depth.py --backends --family depth-anything --frames 1 --repeats 5 "
    "--skip compile,int8,channels,autocast --small-input 294x392": BENCH_SCRIPT,
    "python bench/bench_depth.py --backends --family depth-anything --frames 1 --repeats 5 "
    '--skip "compile,int8,channels,autocast,onnxruntime,openvino fp32,again" --small-input 364x490': BENCH_SCRIPT,
    "python bench/bench_depth.py --backends --family depth-anything --frames 1 --repeats 5 "
    '--skip "compile,int8,channels,autocast,onnxruntime,again" --small-input 364x490': BENCH_SCRIPT,
    "python bench/eval_depth_heldout.py configs/sim-compact.yaml --seeds 1000-1001 --frames 25 --set run.collision_monitor=off":
        "minutes: flies held-out worlds with several estimators (a measurement, bench/)",
    "mononav reconstruct ../shared/datasets/mononav-demo-hallway --set 'depth={type: compact}' --set retarget.camera=auto "
    "--output runs/demo-compact":
        "minutes: reconstructs all 91 frames of the demo flight with the compact network",
    "python bench/real_hallway_walls.py runs/demo-compact ../shared/datasets/mononav-demo-hallway":
        "needs the 91-frame reconstruction of the line above; a measurement (bench/)",
    "mononav record-training-data configs/training-data.yaml --out runs/training-data/sim-s0-199 --seeds 0-199 "
    "--families all --frames-per-world 100 --artifacts mixed --workers 2 --view-camera "
    """'{"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5}'""":
        "hours: 200 worlds x 100 frames (README's record-training-data line records 3 worlds x 10 frames)",
    "mononav record-training-data configs/training-data.yaml --out runs/training-data --seeds 200-359 "
    '--frames-per-world 15 --view-camera "$CAM" --workers 2':
        "hours: 160 worlds (the record of how the shipped model's data was made)",
    "mononav record-training-data configs/training-data.yaml --out runs/training-data-standard --seeds 400-479 "
    '--frames-per-world 15 --view-camera "$CAM" --set vehicle.world.appearance.randomize=false '
    "--set vehicle.world.random_obstacles=2 --workers 2":
        "hours: 80 worlds (the record of how the shipped model's data was made)",
    "mononav record-training-data configs/training-data.yaml --out runs/training-data-standard-480 --seeds 480-599 "
    '--frames-per-world 15 --view-camera "$CAM" --set vehicle.world.appearance.randomize=false '
    "--set vehicle.world.random_obstacles=2":
        "minutes: 120 x 7 worlds (the record of how compact-hallway-v2's data was made)",
    "mononav record-training-data configs/training-data.yaml --out runs/training-data-random-600 --seeds 600-719 "
    '--frames-per-world 15 --view-camera "$CAM"':
        "minutes: 120 x 7 worlds (the record of how compact-hallway-v2's data was made)",
    "mononav train-depth configs/train-depth-v2.yaml":
        "half an hour, and needs the recordings of the two lines above in runs/ (plugins/depth/tests trains "
        "and fine-tunes a small network end to end through the same code)",
    "mononav train-depth configs/train-depth.yaml [--set KEY=VALUE ...] [--out DIR] [--resume] [--teacher DEPTH_PLUGIN]":
        "the synopsis of train-depth: many minutes (plugins/depth/tests/test_compact_training.py trains a small "
        "network end to end through the same code)",
    'mononav bench benchmarks/standard.yaml --out runs/bench-compact-v2 --workers 2 --variant "compact:depth={type: compact}"':
        "an hour on 2 cores: the standard suite with the compact network (tests/test_bench_run.py flies a small suite)",
    'mononav bench benchmarks/standard.yaml --out runs/bench-compact-v2-artifacts --workers 2 --variant '
    '"compact-artifacts:depth={type: compact};vehicle.camera.artifacts={noise_std: 6, blobs_per_frame: 0.5, '
    'overexposure_probability: 0.05, line_glitch_probability: 0.05}"':
        "an hour on 2 cores: the standard suite with the compact network and camera artifacts",
    "python bench/bench_monitor_summary.py runs/bench-compact-v1/episodes.jsonl runs/bench-compact-v2/episodes.jsonl "
    "--pair v2 v1":
        "needs the two suite runs of the lines around it (a measurement, bench/)",
    "mononav bench benchmarks/standard.yaml --out runs/bench-check --workers 2":
        "many minutes: the standard suite is 65 episodes on Ray (tests/test_bench_run.py flies a small suite)",
    # docs/planners.md
    "OMP_NUM_THREADS=1 python bench/bench_planners.py --route-only --route-repeats 40": BENCH_SCRIPT,
    "python bench/bench_route_growth.py": BENCH_SCRIPT,
    "python bench/bench_route_episode.py configs/default.yaml open-hall-columns 0": BENCH_SCRIPT,
    "python bench/bench_route_episode.py configs/default.yaml open-hall-columns 0 "
    '"vehicle.world.hall_size_m=[40,20]" "run.goal_m=[34,4,0.4]" run.max_time_s=240': BENCH_SCRIPT,
    # docs/results.md
    "python bench/plan_time_split.py configs/default.yaml t-intersection 0 run.max_time_s=20": BENCH_SCRIPT,
    "python bench/plan_time_split.py configs/paper.yaml t-intersection 0 run.max_time_s=20": BENCH_SCRIPT,
    "python bench/bench_monitor_summary.py runs/bench-s3-monitor-da87bb7/episodes.jsonl --pair default monitor-off":
        "reads the episodes.jsonl of the suite run above, which only that run (minutes of flying) makes",
    "python bench/bench_monitor_summary.py runs/bench-s3-slowdown-67f46e8/episodes.jsonl --pair slowdown-0.75 default":
        "reads the episodes.jsonl of the suite run above, which only that run (minutes of flying) makes",
    "python bench/bench_monitor_summary.py runs/bench-standard-monitor-2842c8a/episodes.jsonl --pair monitor-off default":
        "reads the episodes.jsonl of the suite run above, which only that run (an hour of flying) makes",
    "python bench/bench_monitor_summary.py runs/bench-standard-6af292a/episodes.jsonl --pair monitor-off default":
        "reads the episodes.jsonl of the suite run above, which only that run (an hour of flying) makes",
})
# Every `mononav bench` suite line of docs/results.md: the record of how each table was made.
NOT_RUN.update({command: SUITE_RUN for command in (
    'mononav bench benchmarks/standard.yaml --out runs/bench-compact --workers 2 --variant "compact:depth={type: compact}"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-compact-off --workers 2 "
    '--variant "compact-monitor-off:depth={type: compact};run.collision_monitor=off"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-compact-env --workers 2 "
    '--variant "compact-envelope:depth={type: compact};run.collision_monitor.depth_near_knee_m=0;'
    'run.collision_monitor.depth_near_factor=1.6"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-compact-declared --workers 2 "
    '--variant "compact-declared:depth={type: compact}"',
    "mononav bench benchmarks/standard-3.yaml --out runs/bench-s3-slowdown --workers 2 --variant default "
    '--variant "default-slow-narrow:run.collision_monitor.slowdown_margin_m=0.05" '
    '--variant "compact-slow-narrow:depth={type: compact};run.collision_monitor.slowdown_margin_m=0.05"',
    "mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-monitor-dead-end-horizon "
    "--variant horizon --variant horizon-monitor-off",
    "mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-monitor-dead-end-primitives "
    "--variant primitives --variant primitives-monitor-off",
    "mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-monitor-dead-end-rrtstar "
    "--variant rrtstar --variant rrtstar-monitor-off",
    "mononav bench benchmarks/standard-3.yaml --workers 0 --out runs/bench-standard-3-monitor "
    '--variant default --variant "monitor-off:run.collision_monitor=off"',
    'mononav bench benchmarks/standard.yaml --out runs/bench-compact-5a55632 --workers 2 --variant "compact:depth={type: compact}"',
    "mononav bench benchmarks/standard-3.yaml --out runs/bench-s3-monitor-da87bb7 --workers 2 "
    '--variant default --variant "monitor-off:run.collision_monitor=off"',
    "mononav bench benchmarks/standard-3.yaml --out runs/bench-s3-slowdown-67f46e8 --workers 2 --variant default "
    '--variant "monitor-off:run.collision_monitor=off" --variant "slowdown-0.75:run.collision_monitor.slowdown_scale=0.75"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-standard-monitor-2842c8a --workers 2 "
    '--variant default --variant "monitor-off:run.collision_monitor=off"',
    "mononav bench benchmarks/dead-end.yaml --out runs/bench-dead-end-2842c8a --workers 2 --variant horizon "
    "--variant primitives --variant rrtstar",
    "mononav bench benchmarks/standard.yaml --out runs/bench-standard-6af292a --workers 2 "
    '--variant default --variant "monitor-off:run.collision_monitor=off"',
    "mononav bench benchmarks/dead-end.yaml --out runs/bench-dead-end-6af292a --workers 2 --variant horizon "
    "--variant primitives --variant rrtstar",
    "mononav bench benchmarks/standard.yaml --out runs/bench-rrtstar-77212b1 --workers 2 "
    '--variant "rrtstar:planner={type: rrtstar}" '
    '--variant "rrtstar-monitor-off:planner={type: rrtstar};run.collision_monitor=off"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-1220-cone --workers 2 "
    '--variant "cone20:map.recent_obstacles_path_m=2.0;map.recent_obstacles_cone_deg=20;map.recent_obstacles_min_z_m=0.25"',
    'mononav bench benchmarks/standard.yaml --out runs/bench-1220b --workers 2 --variant default '
    '--variant "rrtstar:planner={type: rrtstar}"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-1220 --workers 2 --variant default "
    '--variant "paper:planner={type: primitives, preset: paper-hardware};recoveries=[];map.recent_obstacles_path_m=0" '
    '--variant "rrtstar:planner={type: rrtstar}"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-goalradius-paired --workers 2 "
    '--variant "radius-off:planner.route_goal_radius_m=0" --variant default',
    "mononav bench benchmarks/standard.yaml --out runs/bench-carve2 --workers 2 --resume "
    '--variant default --variant "carve:map.carve_contradicted=true"',
    "mononav bench benchmarks/standard.yaml --out runs/bench-standard --workers 2 "
    '--variant default --variant "paper:planner={type: primitives, preset: paper-hardware};recoveries=[]"',
)})

CONCRETE = {
    "mononav plugins [--json] [--check]":
        ["mononav plugins", "mononav plugins --json", "mononav plugins --check"],
    "mononav reconstruct DATASET_OR_RUN --set 'depth={type: multiview}'":
        ["mononav reconstruct {run} --set 'depth={type: multiview}' --max-frames 8 --output runs/reconstructed"],
    "mononav replay RUN_OR_DATASET":
        ["mononav replay {dataset} --max-frames 8 --output runs/replayed"],
    "mononav export RUN --format mcap":
        ["mononav export {run} --format mcap"],
    "mononav calibrate IMAGES... --board chessboard --cols 9 --rows 6 --square-mm 25":
        ["mononav calibrate {images} --board chessboard --cols 9 --rows 6 --square-mm 25 --output runs/intrinsics.json"],
    "mononav view RUN_OR_DATASET":
        ["mononav view {run}"],
    "mononav --disable-plugin NAME run ...":
        ["mononav --disable-plugin mononav-rerun run configs/default.yaml --viewer rerun"],
    "mononav view RUN_FOLDER":
        ["mononav view {run}"],
    "mononav view RUN_FOLDER --rebuild":
        ["mononav view {run} --rebuild"],
    "mononav view DATASET --output demo.rrd":
        ["mononav view {dataset} --output demo.rrd"],
    # docs/multiview.md's accuracy measurement flies the whole episode (115 / 93 frames, 57-72 CPU s each):
    # the same commands on their first 20 frames (README's `mononav run configs/sim-multiview.yaml`
    # flies the whole episode with the same estimator)
    "mononav eval-depth configs/sim-multiview.yaml":
        ["mononav eval-depth configs/sim-multiview.yaml --frames 20"],
    "mononav eval-depth configs/sim-multiview.yaml --set vehicle.world.texture=white-walls":
        ["mononav eval-depth configs/sim-multiview.yaml --set vehicle.world.texture=white-walls --frames 20"],
    # docs/perception.md's int8 measurement, its export cache in the scratch folder instead of /tmp/h8
    "MONONAV_CACHE_DIR=/tmp/h8/cache mononav eval-depth configs/sim-compact.yaml --frames 25 --json "
    "--set seed=0 --set depth.backend=openvino --set depth.precision=int8":
        ["MONONAV_CACHE_DIR=runs/h8-cache mononav eval-depth configs/sim-compact.yaml --frames 25 --json "
         "--set seed=0 --set depth.backend=openvino --set depth.precision=int8"],
    # synopses of docs/benchmarks.md and docs/datasets.md: the concrete lines above where they are the same
    # command (run once, shared), else the smallest suite
    "mononav bench SUITE.yaml [--workers N] [--address ADDR] [--out DIR] [--resume] [--variant NAME[:KEY=VALUE;...]]... "
    "[--keep-runs] [--no-progress] [--no-png]":
        ["mononav bench benchmarks/smoke.yaml --workers 0 --out runs/bench-smoke --variant default --no-progress --no-png"],
    "mononav reconstruct DATASET [--config FILE] [--set KEY=VALUE] [--output DIR] [--use-recorded-depth] "
    "[--format auto|mononav|tum] [--lenient] [--stride N] [--max-frames N] [--no-derived]":
        ["mononav reconstruct {run} --set 'depth={type: multiview}' --max-frames 8 --output runs/reconstructed"],
    "mononav replay RUN_OR_DATASET [--config FILE] [--set KEY=VALUE] [--output DIR] [--use-recorded-depth] [--final-map] "
    "[--map FILE] [--use-run-map] [--every N] [--fps F] [--no-video] [--no-draw] [dataset options as above]":
        ["mononav replay {dataset} --max-frames 8 --output runs/replayed"],
    "mononav export RUN [--format mcap] [--output FILE.mcap] [--overwrite]":
        ["mononav export {run} --format mcap"],
    "mononav export CONFIG --fly [--set KEY=VALUE] [--run-output DIR] [--output FILE.mcap] [--map-period-s S]":
        ["mononav export configs/default.yaml --fly --set run.max_time_s=10 --set output.record_views=true "
         "--run-output runs/flight1"],
    "mononav calibrate IMAGES... --board chessboard --cols N --rows M --square-mm S [--model radtan|fisheye] "
    "[--output intrinsics.json] [--check] [--target kinect|FILE.json]":
        ["mononav calibrate {images} --board chessboard --cols 9 --rows 6 --square-mm 25 --output runs/intrinsics.json"],
}

# Documented sequences: a command that reads what an earlier documented command wrote. The earlier
# one runs first (once per module: its own test reuses that run).
DEPENDS = {
    "mononav export runs/flight1 --output runs/flight1-again.mcap":
        "mononav export configs/default.yaml --fly --set run.max_time_s=10 --set output.record_views=true "
        "--run-output runs/flight1",
}

# Documented results other than exit 0: (exit status, a substring of stdout + stderr).
EXPECT = {
    "mononav --disable-plugin mononav-rerun run configs/default.yaml --viewer rerun": (2, "disabled"),
}

# Commands (after CONCRETE) that need the {run} fixture or fly, reconstruct or replay: slow.
SLOW_PATTERN = re.compile(
    r"\{run\}|\{dataset\}|^(\S+=\S+ )*mononav (run|eval-depth|reconstruct|replay|record-training-data|train-depth"
    r"|export \S+ --fly|bench (?!report))\b")


# -- extraction ------------------------------------------------------------------------------------

@dataclass
class DocCommand:
    text: str
    where: list[str] = field(default_factory=list)


def strip_comment(line: str) -> str:
    """``line`` without a trailing shell comment (a ``#`` outside quotes, at the start or after a blank)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip()
    return line.rstrip()


def fenced_blocks(path: Path):
    """(tag, [(line number, text)]) for every fenced block of a Markdown file."""
    for tag, body in blocks(path):
        if tag != INDENTED:
            yield tag, body


def blocks(path: Path):
    """(tag, [(line number, text)]) for every code block of a Markdown file: the fenced ones with
    their language tag, and the indented ones (4 spaces after a blank line, outside a fence) as
    ``INDENTED``, their lines with those 4 spaces removed."""
    fence, body, indented, blank_before = None, [], [], True
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        stripped = line.strip()
        if fence is None and indented:
            if line.startswith("    ") or not stripped:
                indented.append((number, line[4:]))
                continue
            while indented and not indented[-1][1].strip():
                indented.pop()
            yield INDENTED, indented
            indented = []
        if fence is None:
            m = re.match(r"^(```+|~~~+)\s*([\w+-]*)", stripped)
            if m:
                fence, tag, body = m.group(1), m.group(2).lower(), []
            elif line.startswith("    ") and stripped and blank_before:
                indented = [(number, line[4:])]
        elif stripped.startswith(fence) and not stripped[len(fence):].strip():
            yield tag, body
            fence = None
        else:
            body.append((number, line))
        blank_before = not stripped
    if indented:
        yield INDENTED, indented


def is_shell_block(body) -> bool:
    """An indented block is shell when its first line other than a ``#`` comment starts with a command."""
    first = next((t.strip() for _, t in body if t.strip() and not t.strip().startswith("#")), "")
    return bool(INDENTED_COMMAND.match(first))


def commands_in(path: Path):
    """(line number, command) for each shell command in ``path``: the lines of its shell-tagged
    fences, and of its indented blocks whose first line starts with a command (``mononav``,
    ``python``, ``pip``, ``ray``, a ``*.py`` script, after any ``VAR=value``). In an indented
    block a line indented deeper than the one above it, which does not end in a backslash, wraps
    that line (a synopsis such as ``mononav bench SUITE.yaml [--workers N]`` over two lines)."""
    for tag, body in blocks(path):
        if tag == INDENTED:
            if not is_shell_block(body):
                continue
        elif tag not in SHELL_TAGS:
            continue
        found: list[list] = []
        pending, start = "", None
        for number, line in body:
            text = line.strip()
            if tag == "console":
                if pending:
                    pass
                elif text.startswith("$ "):
                    text = text[2:]
                else:
                    continue
            if not pending and (not text or text.startswith("#")):
                continue
            if tag == INDENTED and not pending and found and line[:1].isspace():
                found[-1][1] = strip_comment(found[-1][1] + " " + text)  # a wrapped synopsis line
                continue
            start = start or number
            if text.endswith("\\"):
                pending += text[:-1].rstrip() + " "
                continue
            command = strip_comment(pending + text)
            pending = ""
            if command:
                found.append([start, command])
            start = None
        yield from (tuple(item) for item in found)


def documented_commands() -> dict[str, DocCommand]:
    found: dict[str, DocCommand] = {}
    for path in DOC_FILES:
        for number, command in commands_in(path):
            found.setdefault(command, DocCommand(command)).where.append(f"{path.relative_to(REPO)}:{number}")
    return found


DOCUMENTED = documented_commands()


def concrete(command: str) -> list[str]:
    return CONCRETE.get(command, [command])


def is_slow(command: str) -> bool:
    return any(SLOW_PATTERN.search(c) for c in concrete(command)) or (command in DEPENDS and is_slow(DEPENDS[command]))


def params():
    for command, doc in DOCUMENTED.items():
        marks = [pytest.mark.slow] if command not in NOT_RUN and is_slow(command) else []
        yield pytest.param(command, id=f"{doc.where[0]}:{command[:60]}", marks=marks)


# -- the scratch repository and its inputs ---------------------------------------------------------

@dataclass
class Scratch:
    root: Path                     # <tmp>/work/main: the cwd of every command
    env: dict
    cache: dict = field(default_factory=dict)

    def run(self, command: str, expect_status: int = 0, expect_text: str | None = None, env: dict | None = None) -> str:
        result = subprocess.run(["bash", "-c", command], cwd=self.root, env={**self.env, **(env or {})},
                                capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S)
        output = result.stdout + result.stderr
        assert result.returncode == expect_status, (
            f"{command!r} exited {result.returncode}, expected {expect_status}:\n{output[-4000:]}")
        if expect_text is not None:
            assert expect_text in output, f"{command!r}: {expect_text!r} not in its output:\n{output[-4000:]}"
        return output


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    base = tmp_path_factory.mktemp("docs")
    root = base / "work" / "main"
    root.mkdir(parents=True)
    skip = {".git", "runs", "build", ".pytest_cache", "configs", "benchmarks"}
    for entry in REPO.iterdir():
        if entry.name in skip or entry.name.endswith(".egg-info"):
            continue
        (root / entry.name).symlink_to(entry)
    shutil.copytree(REPO / "configs", root / "configs")
    shutil.copytree(REPO / "benchmarks", root / "benchmarks")
    if SHARED_DATASET.is_dir():
        target = base / "work" / "shared" / "datasets" / SHARED_DATASET.name
        shutil.copytree(SHARED_DATASET, target)
        read_only(target)
    home = base / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in {"DISPLAY", "WAYLAND_DISPLAY", "RAY_ADDRESS", "MONONAV_DISABLE_PLUGINS", "PYTEST_ADDOPTS"}}
    env.update(HOME=str(home), MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}")
    yield Scratch(root, env)
    for path in base.rglob("*"):  # let pytest clean up the read-only copy
        if path.is_dir() and not path.is_symlink():
            path.chmod(0o755)


def read_only(folder: Path):
    for path in sorted(folder.rglob("*"), reverse=True):
        path.chmod(0o555 if path.is_dir() else 0o444)
    folder.chmod(0o555)


def dataset(s: Scratch) -> str:
    path = s.root.parent / "shared" / "datasets" / SHARED_DATASET.name
    if not path.is_dir():
        pytest.skip(f"needs the demo dataset {SHARED_DATASET} (../shared/datasets/mononav-demo-hallway), absent here")
    return str(path)


# The documented command whose run folder stands for RUN / RUN_FOLDER / RUN_OR_DATASET ({run}): a
# 12 s default-config flight that also saved its flight.rrd (docs/viewer.md), run once for both uses.
RUN_SOURCE = "mononav run configs/default.yaml --set run.max_time_s=12 --viewer rerun:save"


def a_run(s: Scratch) -> str:
    """A finished default-config run folder (RUN_SOURCE's, made once per module)."""
    if "run" not in s.cache:
        out = run_line(RUN_SOURCE, s)
        folders = re.findall(r"^outputs: (\S+)$", out, flags=re.M)
        assert folders, out
        s.cache["run"] = str((s.root / folders[-1]).resolve())
    return s.cache["run"]


def chessboard_images(s: Scratch) -> str:
    if "images" not in s.cache:
        import cv2

        from test_calibrate import RADTAN, board_poses, render_board

        folder = s.root / "runs" / "board"
        folder.mkdir(parents=True, exist_ok=True)
        for i, T in enumerate(board_poses(6)):
            cv2.imwrite(str(folder / f"board{i}.png"), render_board(RADTAN, T))
        s.cache["images"] = "runs/board/*.png"
    return s.cache["images"]


def calib_images(s: Scratch):
    """docs/mavlink.md's ``calib/*.png``: "your images", here the rendered boards of ``{images}``."""
    chessboard_images(s)
    (s.root / "calib").mkdir(exist_ok=True)
    for image in (s.root / "runs" / "board").glob("*.png"):
        shutil.copy(image, s.root / "calib" / image.name)


def bench_episodes(s: Scratch, out: str = "runs/bench"):
    """An episodes.jsonl for ``mononav bench report OUT`` (the rows tests/test_bench_report.py uses)."""
    import json

    from test_bench_report import synthetic_rows

    folder = s.root / out
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(row) + "\n" for row in synthetic_rows()))


def readme_example_output() -> list[str]:
    """The lines of the README's example of what ``mononav run`` prints."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"`mononav run` prints .*?\n```\n(.*?)\n```", text, flags=re.S)
    assert m, "README.md: the example of what `mononav run` prints is gone"
    return m.group(1).splitlines()


PROGRESS_LINE = re.compile(r"^t=\s*-?[\d.]+s frames=")


def check_default_run(output: str):
    """The quick start's run reaches the goal, and prints what the README's example shows: the same
    keys on the results line, then the same kinds of lines."""
    # the progress line off a terminal (stderr, "t=  3.50s frames= ... [plan]") is not part of the example
    lines = [line for line in output.splitlines() if line.strip() and not PROGRESS_LINE.match(line)]
    results = next((line for line in lines if line.startswith("outcome=")), None)
    assert results is not None, output
    assert results.startswith("outcome=goal_reached "), results
    example = readme_example_output()
    keys = lambda line: [item.split("=")[0] for item in line.split()]  # noqa: E731
    assert keys(example[0]) == keys(results), f"README example {example[0]!r} vs printed {results!r}"
    kinds = lambda ls: [line.split(":")[0] for line in ls if not line.startswith("outcome=")]  # noqa: E731
    assert kinds(example) == kinds(lines[lines.index(results):]), (example, lines)


# Checks of a command's output beyond its exit status (keyed like EXPECT).
CHECK = {
    "mononav run configs/default.yaml": check_default_run,
    "mononav plugins --kind planners": lambda out: re.search(r"planners\s+creep\s+mononav-hover\s+0\.1\.0", out) or
    pytest.fail(f"the example planner creep is not listed:\n{out}"),
}

def hover_installed(s: Scratch) -> dict:
    """docs/plugins.md's example distribution mononav-hover, "installed" from the doc's own blocks:
    its module and a dist-info with its entry points on PYTHONPATH (what ``pip install -e`` gives
    the entry-point lookup). Returns the environment that has it."""
    import tomllib

    if "hover" not in s.cache:
        text = (REPO / "docs" / "plugins.md").read_text(encoding="utf-8")
        blocks = {}
        for name, tag in (("pyproject.toml", "toml"), ("mononav_hover.py", "python")):
            m = re.search(rf"`mononav-hover/{re.escape(name)}`:\s*```{tag}\n(.*?)\n```", text, flags=re.S)
            assert m, f"docs/plugins.md: the {name} of the mononav-hover example is gone"
            blocks[name] = m.group(1)
        project = tomllib.loads(blocks["pyproject.toml"])["project"]
        site = s.root.parent.parent / "hover-site"
        info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
        info.mkdir(parents=True)
        (site / "mononav_hover.py").write_text(blocks["mononav_hover.py"] + "\n")
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
        (info / "entry_points.txt").write_text("".join(
            f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in points.items())
            for group, points in project["entry-points"].items()))
        s.cache["hover"] = str(site)
    return {"PYTHONPATH": os.pathsep.join(filter(None, [s.cache["hover"], s.env.get("PYTHONPATH")]))}


# Run before a command (keyed like EXPECT): what the docs assume exists already; may return
# environment variables for the command.
SETUP = {
    "mononav bench report runs/bench": bench_episodes,
    "mononav bench report runs/bench-standard": lambda s: bench_episodes(s, "runs/bench-standard"),
    "mononav calibrate calib/*.png --board chessboard --cols 9 --rows 6 --square-mm 25 --output intrinsics.json": calib_images,
    "mononav plugins --kind planners": hover_installed,
    "mononav run configs/default.yaml --set 'planner={type: creep, speed_m_s: 0.3}'": hover_installed,
}

FILLERS = {"{run}": a_run, "{dataset}": dataset, "{images}": chessboard_images}


def fill(command: str, s: Scratch) -> str:
    for placeholder, make in FILLERS.items():
        if placeholder in command:
            command = command.replace(placeholder, make(s))
    return command


# -- the tests -------------------------------------------------------------------------------------

def test_the_docs_show_commands():
    """The extraction finds the README's quick start and commands in several docs."""
    assert "mononav run configs/default.yaml" in DOCUMENTED
    assert "python -m pytest -n 2" in DOCUMENTED or any(c.startswith("python -m pytest") for c in DOCUMENTED)
    files = {w.split(":")[0] for doc in DOCUMENTED.values() for w in doc.where}
    assert "README.md" in files and len(files) >= 3, files


def test_every_table_key_is_a_documented_command():
    keys = set(NOT_RUN) | set(CONCRETE) | set(DEPENDS) | set(DEPENDS.values())
    stale = [k for k in sorted(keys) if k not in DOCUMENTED]
    assert not stale, ("these table keys match no command in README.md or docs/*.md any more; "
                       f"update tests/test_docs_commands.py to the changed command: {stale}")
    expected = {c for command in DOCUMENTED for c in concrete(command)}
    extra = (set(EXPECT) | set(SETUP) | set(CHECK)) - expected
    assert not extra, extra


def test_no_command_hides_in_an_untagged_block():
    """A fenced block without a language, or an indented block that does not start with a command,
    that shows ``mononav``/``python`` command lines must be tagged ``bash`` (or start with its command)
    so this test runs it. Output listings and YAML are fine untagged; a block tagged ``text`` says
    "a record, not a command" (docs/results.md keeps one for a script that is gone)."""
    hidden = []
    for path in DOC_FILES:
        for tag, body in blocks(path):
            if tag and not (tag == INDENTED and not is_shell_block(body)):
                continue
            for number, line in body:
                if re.match(r"^ {0,3}(\S+=\S+ )*(mononav|python|pip) ", line):
                    hidden.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not hidden, "tag these blocks ```bash:\n" + "\n".join(hidden)


def test_comment_stripping_and_continuations(tmp_path):
    assert strip_comment("mononav run a.yaml   # fly") == "mononav run a.yaml"
    assert strip_comment("mononav run a.yaml --set 'x=# not a comment'") == "mononav run a.yaml --set 'x=# not a comment'"
    assert strip_comment("echo a#b") == "echo a#b"
    doc = tmp_path / "d.md"
    doc.write_text("```bash\n# only a comment\nmononav a \\\n  --b   # c\n```\n```console\n$ mononav x\noutput\n```\n"
                   "```\nmononav hidden\n```\n")
    assert list(commands_in(doc)) == [(3, "mononav a --b"), (7, "mononav x")]
    # indented blocks: a command block (a wrapped synopsis joined, a backslash continued), a YAML one skipped
    doc.write_text("text\n\n    mononav s A [--b B]\n               [--c]\n    X=1 python t.py \\\n        --d   # e\n\n"
                   "then\n\n    name: standard\n    mononav: not a command\n\n- a list\n    mononav in a list item\n")
    assert list(commands_in(doc)) == [(3, "mononav s A [--b B] [--c]"), (5, "X=1 python t.py --d")]
    assert [tag for tag, _ in blocks(doc)] == [INDENTED, INDENTED]


@pytest.mark.parametrize("command", list(params()))
def test_documented_command_runs(command, scratch):
    if command in NOT_RUN:
        pytest.skip(f"not run: {NOT_RUN[command]}")
    run_documented(command, scratch)


def run_documented(command: str, s: Scratch):
    """Run ``command``'s concrete lines once per module (a later command may depend on it)."""
    key = ("done", command)
    if key in s.cache:
        return
    if command in DEPENDS:
        run_documented(DEPENDS[command], s)
    for line in concrete(command):
        run_line(line, s)
    s.cache[key] = True


def run_line(line: str, s: Scratch) -> str:
    """Run one concrete line, once per module (two documented commands may share it): its output."""
    key = ("line", line)
    if key not in s.cache:
        status, text = EXPECT.get(line, (0, None))
        env = SETUP[line](s) if line in SETUP else None
        if "shared/datasets/" + SHARED_DATASET.name in line:
            dataset(s)  # skips when this checkout has no ../shared
        output = s.run(fill(line, s), status, text, env)
        if line in CHECK:
            CHECK[line](output)
        s.cache[key] = output
    return s.cache[key]
