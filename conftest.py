"""Suite-wide test configuration: which tests are ``slow``.

``python -m pytest -n 2`` runs everything (README.md, .ci/run); ``-m "not slow"`` is the fast
subset. A test is slow when it carries ``@pytest.mark.slow`` or when the rule below finds that
it, a helper it calls or a fixture it takes (in its own file, a helper module it imports from,
or a conftest.py beside it) flies an episode or starts a process: the loop entry points
(``execute_run``, ``run_combination``, ``Run.execute``), a ``mononav`` subcommand that flies,
reconstructs, replays, benchmarks, views, exports or trains (``main(["run", ...])``), a suite or
a training run, or ``subprocess``. Those are what takes the suite's minutes; the rest are unit
and contract tests. The rule reads the source (no import), once per file.

Under xdist (``-n N`` with no ``--dist`` given) whole files go to a worker (``loadfile``: a file's
module fixtures, such as the docs-commands test's scratch repository and its run, are made once)
and the files that cost most start first (costliest-first keeps the two workers finishing
together; a file's cost here is 10 per slow test and 0.3 per other test, a rank, not a time).
"""

from __future__ import annotations

import ast
import os
from functools import lru_cache
from pathlib import Path

import pytest

# Calls that fly an episode, run a suite or a training, or start a process.
HEAVY_CALLS = frozenset({
    "execute_run", "run_combination", "execute", "start_cli", "run_cli", "Popen", "run_suite", "run_episode",
    "run_episodes", "record_training_data", "train_depth", "train", "reconstruct", "replay",
})
# mononav subcommands that fly, reconstruct, replay, benchmark, view, export or train.
HEAVY_COMMANDS = frozenset({
    "run", "reconstruct", "replay", "bench", "eval-depth", "record-training-data", "train-depth", "export", "view",
})


def _called(node: ast.AST) -> set[str]:
    names: set[str] = set()
    for n in ast.walk(node):
        if not isinstance(n, ast.Call):
            continue
        f = n.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
        if name is None:
            continue
        names.add(name)
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "subprocess":
            names.add("Popen")
        if name == "main" and n.args and isinstance(n.args[0], (ast.List, ast.Tuple)) and n.args[0].elts:
            first = n.args[0].elts[0]
            if isinstance(first, ast.Constant) and first.value in HEAVY_COMMANDS:
                names.add("execute_run")
    return names


@lru_cache(maxsize=None)
def _module(path: Path):
    """(functions by name, {imported name: helper module path}) of a Python file."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError):
        return {}, {}
    functions = {}
    for n in ast.walk(tree):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            functions.setdefault(n.name, n)
    imported = {}
    for n in tree.body:
        if isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            helper = path.parent / (n.module.replace(".", "/") + ".py")
            if helper.is_file():
                for alias in n.names:
                    imported[alias.asname or alias.name] = helper
    return functions, imported


@lru_cache(maxsize=None)
def _heavy(path: Path, name: str, depth: int = 0) -> bool:
    if depth > 8:
        return False
    functions, imported = _module(path)
    fn = functions.get(name)
    if fn is None:
        if name in imported:
            return _heavy(imported[name], name, depth + 1)
        conftest = path.parent / "conftest.py"
        return conftest != path and conftest.is_file() and _heavy(conftest, name, depth + 1)
    calls = _called(fn)
    if calls & HEAVY_CALLS:
        return True
    candidates = (calls | {a.arg for a in fn.args.args}) - {name}
    return any(_heavy(path, c, depth + 1) for c in candidates if c in functions or c in imported
               or (path.parent / "conftest.py").is_file())


# Heavy tests the rule does not see (measured at 1-4 CPU seconds each), by node id prefix.
SLOW_TESTS = {
    "tests/test_calibrate.py::test_radtan_calibration_recovers_the_camera": "ray-traces and calibrates 10 board views",
    "tests/test_calibrate.py::test_fisheye_calibration_recovers_the_camera": "ray-traces and calibrates 8 board views",
    "tests/test_calibrate.py::test_check_retargets_to_the_kinect_camera": "calibrates retargeted board views",
    "tests/test_eval_depth.py::test_": "eval-depth over simulated frames",
    "tests/test_inputs_read_only.py::test_every_command_leaves_its_inputs_untouched": "runs each command",
    "tests/test_depth_envelope.py::test_a_phantom_the_exact_estimator_contradicts": "fuses a flight twice",
    "tests/test_depth_envelope.py::test_switching_the_estimator_changes_the_carve": "fuses a flight per estimator",
    "tests/test_calibrate.py::test_command_writes_mononav_intrinsics": "ray-traces and calibrates 6 board views",
    "plugins/depth/tests/test_depth_backends.py::test_export_load_infer_matches_torch_fp32":
        "exports a model to ONNX / OpenVINO and runs it (9-15 CPU s each)",
    "plugins/depth/tests/test_depth_backends.py::test_corrupt_export_is_rebuilt_with_one_notice": "exports a model twice",
    "plugins/depth/tests/test_depth_backends.py::test_int8_is_opt_in_and_changes_the_output_a_little":
        "exports and quantises a model",
    "plugins/depth/tests/test_depth_backends.py::test_input_size_sets_what_the_network_sees": "exports a model",
    "plugins/depth/tests/test_depth_backends.py::test_changed_weights_make_the_export_stale": "exports a model twice",
    "plugins/depth/tests/test_depth_backends.py::test_backend_version_is_part_of_the_key": "exports a model twice",
    "plugins/depth/tests/test_depth_backends.py::test_other_input_size_is_another_export": "exports a model twice",
    "plugins/depth/tests/test_depth_backends_export.py::": "exports models in child processes (5-14 CPU s each)",
    "plugins/planners/tests/test_planners_route_incremental.py::test_cache_follows_the_map_frame_by_frame[tsdf":
        "fuses a TSDF frame by frame",
    "plugins/depth/tests/test_depth_oracle.py::test_zoedepth_profile_lands_near_table1": "scores many hallway frames",
    "plugins/maps/tests/test_maps_carving.py::test_a_phantom_wall_the_band_never_reaches_again_is_carved": "fuses many frames",
    "plugins/maps/tests/test_maps_carving.py::test_one_contradicting_frame_is_one_vote_not_a_verdict": "fuses many frames",
    # measured at 1.4-5.5 CPU s each in the fast subset (per-test CPU, 2026-12-22): fusing many frames,
    # a whole map against its reference, an episode the rule does not see
    "plugins/maps/tests/test_maps_recent_obstacles.py::test_clearance_is_the_exact_distance_to_fused_or_recent_cells":
        "fuses frames into both maps and checks every cell's clearance",
    "plugins/maps/tests/test_maps_recent_obstacles.py::test_drifted_head_on_wall_is_kept_clear": "fuses a drifting approach",
    "plugins/maps/tests/test_maps_recent_obstacles.py::test_a_wall_seen_at_range_stays": "fuses an approach to a wall",
    "plugins/maps/tests/test_maps_carving.py::test_carving_survives_the_sliding_window_rebuild": "fuses many frames",
    "plugins/maps/tests/test_maps_carving.py::test_readings_the_depth_error_allows_carve_nothing": "fuses many frames",
    "plugins/maps/tests/test_maps_carving.py::test_a_thin_post_in_front_of_a_far_wall_is_kept": "fuses many frames",
    "plugins/maps/tests/test_maps_occupancy_reference.py::test_map_agrees_with_the_reference_map": "a map against its reference",
    "plugins/maps/tests/test_maps_occupancy_reference.py::test_coarse_carving_is_a_subset_of_the_exact_rule":
        "a map against its reference",
    "plugins/maps/tests/test_maps_tsdf.py::TestTSDFContract::test_save_load_round_trip": "fuses, saves and loads a TSDF",
    "tests/test_run_story.py::test_the_dead_end_tells_each_recovery_and_the_stop": "flies a dead end with its recoveries",
    "tests/test_reliability_datasets.py::test_frame_jitter_recording_round_trips": "writes and plays back a recording",
    "tests/test_plugin_kit_playback.py::test_existing_outputs_are_refused_unless_overwrite_and_never_merged":
        "plays back a recording three times",
    "tests/test_docs_recovery_examples.py::test_the_planners_doc_recoveries_example_is_a_valid_config":
        "builds the doc's stack and runs the recovery contract",
    "plugins/planners/tests/test_planners_rrtstar.py::test_successive_replans_use_fresh_but_reproducible_seeds":
        "plans RRT* several times",
}


def flies_or_spawns(item) -> bool:
    path = getattr(item, "path", None)
    fn = getattr(item, "function", None)
    if path is None or fn is None or Path(path).suffix != ".py":
        return False
    return _heavy(Path(path), fn.__name__)


def pytest_collection_modifyitems(config, items):
    used = set()
    for item in items:
        listed = [prefix for prefix in SLOW_TESTS if item.nodeid.startswith(prefix)]
        used.update(listed)
        if item.get_closest_marker("slow") is None and (listed or flies_or_spawns(item)):
            item.add_marker(pytest.mark.slow)
    files = {item.nodeid.split("::")[0] for item in items}
    stale = [p for p in SLOW_TESTS if p not in used and p.split("::")[0] in files]
    if stale:
        raise pytest.UsageError(f"conftest.py SLOW_TESTS: no collected test starts with {stale}; update the list")
    if getattr(config, "workerinput", {}).get("mononav_costliest_files_first"):
        items[:] = costliest_files_first(items)


# -- xdist: whole files to a worker, the costliest first -----------------------------------------

SLOW_COST, FAST_COST = 10.0, 0.3


def _dist_given(config) -> bool:
    words = [*map(str, config.invocation_params.args), *os.environ.get("PYTEST_ADDOPTS", "").split(),
             *config.getini("addopts")]
    return any(w == "-d" or w.startswith("--dist") for w in words)


def _restore_ctrl_c() -> None:
    """A test run started as a background job of a non-interactive shell (``cmd &``, ``nohup``)
    inherits SIGINT ignored, and then Python installs no KeyboardInterrupt handler and every child
    inherits the ignore: the tests that press Ctrl-C (a real SIGINT) would see nothing happen.
    Restore Python's own handler here; children then start with SIGINT at its default."""
    import signal

    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_configure(config):
    _restore_ctrl_c()  # in the controller and in each xdist worker
    if hasattr(config, "workerinput") or getattr(config.option, "dist", "no") != "load" or _dist_given(config):
        return
    config.option.dist = "loadfile"
    config.option.loadscopereorder = False  # our order, not xdist's count of tests per file
    config.stash[_BY_FILE] = True


_BY_FILE = pytest.StashKey[bool]()


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    node.workerinput["mononav_costliest_files_first"] = node.config.stash.get(_BY_FILE, False)


def pytest_report_header(config):
    if config.stash.get(_BY_FILE, False):
        return "xdist: whole files per worker, the costliest files first (conftest.py)"
    return None


def costliest_files_first(items: list) -> list:
    """``items`` with each file's tests together, in their own order, the files by falling cost."""
    files: dict[str, list] = {}
    for item in items:
        files.setdefault(item.nodeid.split("::")[0], []).append(item)
    cost = {f: sum(SLOW_COST if i.get_closest_marker("slow") else FAST_COST for i in its) for f, its in files.items()}
    order = sorted(files, key=lambda f: -cost[f])  # stable: equal costs keep the collection order
    return [item for f in order for item in files[f]]
