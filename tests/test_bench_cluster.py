"""``mononav bench --address auto`` (issue 26 item 8): it joins only the cluster the last
``ray start`` on this machine made (or the one ``RAY_ADDRESS`` names), says so in a warning line
naming it, and refuses when there is none or when another user started it.

Ray's own discovery runs for real on a Ray temp folder of the test's own (``RAY_TMPDIR``), so no
cluster of this machine's is seen or touched; a cluster file is written there as ``ray start``
leaves it. One slow test starts a real head (Ray's test cluster, which writes the same file)."""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Iterator

import pytest
import yaml

from mononav_core.bench import cluster
from mononav_core.bench.execute import read_rows
from mononav_core.cli import main
from mononav_core.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def ray_tmp(monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An empty Ray temp folder (short: Ray's socket paths under it must fit in 107 bytes)."""
    folder = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))
    monkeypatch.setenv("RAY_TMPDIR", str(folder))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def cluster_file(ray_tmp: Path, address: str) -> Path:
    """The file ``ray start --head`` writes: the address of the last cluster it started."""
    path = ray_tmp / "ray" / "ray_current_cluster"
    path.parent.mkdir(exist_ok=True)
    path.write_text(address)
    return path


def unused_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def suite(folder: Path) -> Path:
    body = {"base": str(REPO / "configs" / "default.yaml"), "set": ["run.max_time_s=1", "run.warm_start_plans=1"],
            "seeds": [0], "cases": [{"family": "straight-hallway", "world": {"obstacles": []}}],
            "variants": {"default": []}}
    path = folder / "suite.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def bench_auto(tmp_path: Path) -> list[str]:
    return ["bench", str(suite(tmp_path)), "--address", "auto", "--out", str(tmp_path / "out"),
            "--no-progress", "--no-png"]


@pytest.fixture
def never_joined(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(target: cluster.Target) -> None:
        raise AssertionError(f"joined {target.describe()}")

    monkeypatch.setattr(cluster, "init", refuse)


@pytest.mark.parametrize("how, flag", [(["--address", "auto"], "--address auto"), ([], "RAY_ADDRESS=auto")])
def test_auto_with_no_cluster_started_is_refused_and_nothing_flies(ray_tmp, tmp_path, monkeypatch, capsys,
                                                                   never_joined, how, flag):
    if not how:
        monkeypatch.setenv("RAY_ADDRESS", "auto")
    args = ["bench", str(suite(tmp_path)), *how, "--out", str(tmp_path / "out"), "--no-progress", "--no-png"]
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("mononav:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"mononav: error: {flag}: no Ray cluster started on this machine with `ray start`"), err
    assert lines[0].endswith("name the cluster with --address HOST:PORT"), err
    assert not (tmp_path / "out" / "episodes.jsonl").exists()


def test_auto_names_the_cluster_it_would_join_before_trying(ray_tmp, tmp_path, capsys):
    address = f"127.0.0.1:{unused_port()}"  # the last `ray start`'s cluster, since gone
    cluster_file(ray_tmp, address)
    target = cluster.resolve(None, "auto", {})
    assert (target.kind, target.address, target.named_by) == ("cluster", address, "found by --address auto")
    assert target.notes == (f"mononav: warning: --address auto joins the Ray cluster at {address}, found on this "
                            f"machine (the last `ray start`), not one you named; name it with --address {address} "
                            "(or RAY_ADDRESS) to silence this",)
    # Through the command: the warning comes first, then the one line saying nothing answers there.
    assert main(bench_auto(tmp_path)) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mononav:")]
    assert lines[0] == target.notes[0], lines
    assert lines[-1].startswith(f"mononav: error: --address auto {address}: nothing answers there"), lines
    assert not (tmp_path / "out" / "episodes.jsonl").exists()


def test_a_named_address_needs_no_warning(ray_tmp, monkeypatch):
    cluster_file(ray_tmp, "127.0.0.1:6379")
    assert cluster.resolve(None, "10.0.0.5:6379", {}).notes == ()
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.6:6379")  # as `ray job submit` sets it: named, auto or not
    joined = cluster.resolve(None, "auto", os.environ)
    assert (joined.address, joined.notes) == ("10.0.0.6:6379", ())


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="giving the file to another user needs root")
def test_auto_refuses_a_cluster_another_user_started(ray_tmp):
    path = cluster_file(ray_tmp, "127.0.0.1:6379")
    os.chown(path, 12345, -1)  # as if user 12345 had run `ray start`
    with pytest.raises(ConfigError, match=r"--address auto: the Ray cluster found on this machine \(127.0.0.1:6379\) "
                                          r"belongs to another user \(uid 12345\)"):
        cluster.resolve(None, "auto", {})


@pytest.mark.slow
def test_auto_joins_the_last_started_head_and_says_so(ray_tmp, tmp_path, monkeypatch, capsys):
    from ray.cluster_utils import Cluster

    monkeypatch.setenv("RAY_memory_monitor_refresh_ms", "0")  # as tests/test_reliability_bench.py's Ray tests
    head = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "object_store_memory": 100 * 1024**2,
                                                         "include_dashboard": False})
    address = head.address
    try:
        assert (ray_tmp / "ray" / "ray_current_cluster").read_text().strip() == address  # as `ray start` leaves it
        assert main(bench_auto(tmp_path)) == 0, capsys.readouterr().err
    finally:
        head.shutdown()
    err = capsys.readouterr().err
    assert f"mononav: warning: --address auto joins the Ray cluster at {address}, found on this machine" in err, err
    assert "ray: Ray cluster (found by --address auto) at " in err and ": 1 node, 1 CPUs" in err, err
    assert [r["node"] is not None for r in read_rows(tmp_path / "out" / "episodes.jsonl")] == [True]
