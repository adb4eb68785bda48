"""Every recovery example in the docs, run as the docs show it (issue 25 item 3): the code is
read from docs/plugins.md itself (the block under "## A recovery"), so the doc cannot drift from
what is tested. It passes the recovery contract, and flown in an episode it is accepted and
flown within the vehicle's limits (the old example planned one 6.28 s setpoint over the 5 s
limit and ended the episode as an error). The refusal line docs/plugins.md quotes for an unmet
``requires`` is the one the core writes."""

from __future__ import annotations

import csv
import re
import types

import pytest

from core_helpers import REPO, write_toy_config
from mononav_core.config import load_config
from mononav_core.interfaces import Context, Recovery
from mononav_core.runner import execute_run
from mononav_core.testing.recoveries import RecoveryContract

DOC = REPO / "docs" / "plugins.md"


def doc_text() -> str:
    return DOC.read_text(encoding="utf-8")


def recovery_examples() -> dict[str, str]:
    """Section title -> the python code of each docs/plugins.md section about recoveries."""
    text = doc_text()
    out = {}
    for m in re.finditer(r"^## (A recovery[^\n]*)\n```python\n(.*?)\n```", text, flags=re.S | re.M):
        out[m.group(1)] = m.group(2)
    assert out, "docs/plugins.md: the '## A recovery' example is gone"
    return out


def load_example(code: str, name: str = "mononav_lookleft") -> types.ModuleType:
    module = types.ModuleType(name)
    exec(compile(code, f"{DOC}:{name}", "exec"), module.__dict__)
    return module


def example_class():
    (code,) = recovery_examples().values()
    module = load_example(code)
    classes = [v for v in vars(module).values() if isinstance(v, type) and issubclass(v, Recovery) and v is not Recovery]
    assert len(classes) == 1, classes
    return classes[0]


def test_the_entry_point_named_in_the_example_is_its_class():
    (code,) = recovery_examples().values()
    m = re.search(r'\[project\.entry-points\."mononav\.recoveries"\] (\S+) = "(\w+):(\w+)"', code)
    assert m, "the example names its entry point in its first line"
    assert m.group(3) == example_class().__name__


class TestTheDocsExampleKeepsTheContract(RecoveryContract):
    @pytest.fixture(params=[{}, {"angle_deg": 360.0, "yaw_rate_rad_s": 1.0}], ids=["defaults", "full-turn"])
    def make_recovery(self, request):
        cls = example_class()
        extra = request.param
        return lambda seed=0: cls(cls.Params(**extra), Context(seed=seed))


def test_the_docs_example_is_flown_within_the_vehicles_limits(tmp_path, registry):
    """The planner stops 3 m short of a wall ahead; look-left's full turn at 1 rad/s (6.28 s of
    yaw) is flown as two 3.14 s setpoints, not one over the 5 s limit; facing the wall again, the
    planner stops, look-left is used up and the episode ends stopped, not as an error."""
    registry.register("recoveries", "look-left", example_class())
    cfg = load_config(write_toy_config(tmp_path, planner={"lookahead_m": 3.0, "min_clearance_m": 0.5},
                                       run={"goal_m": [20, 0, 0.5], "max_time_s": 60},
                                       recoveries=[{"type": "look-left", "angle_deg": 360, "yaw_rate_rad_s": 1.0}]), registry)
    summary, _ = execute_run(cfg, registry, tmp_path / "run")
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "recoveries_exhausted", summary["reason"]
    assert summary["recoveries"] == {"look-left": 1}
    with open(tmp_path / "run" / "steps.csv") as f:
        turns = [r for r in csv.DictReader(f) if float(r["yaw_rate_rad_s"]) != 0.0]
    assert [float(r["yaw_rate_rad_s"]) for r in turns] == [1.0, 1.0]
    assert [float(r["duration_s"]) for r in turns] == pytest.approx([3.14159] * 2, abs=1e-4)


def test_the_quoted_requires_refusal_is_the_cores():
    from mononav_core.episode.recovery import recovery_problems

    class Needs(Recovery):
        requires = frozenset({"semantic_labels"})

        def attempt(self, request):
            return None

    bare = type("Bare", (), {"provides": frozenset()})
    (line,) = recovery_problems([("recoveries[1]", "NAME", Needs)], dict.fromkeys(("vehicle", "map", "planner", "depth"), bare),
                                {"vehicle": "sim", "map": "tsdf", "planner": "primitives", "depth": "oracle"})
    flat = " ".join(doc_text().split())
    assert f"`config.yaml: {line}`" in flat, line


def planners_doc_recoveries() -> list[dict]:
    """The ``recoveries:`` YAML example of docs/planners.md's "Recoveries" section."""
    import yaml

    text = (REPO / "docs" / "planners.md").read_text(encoding="utf-8")
    section = text[text.index("\n## Recoveries\n"):]
    m = re.search(r"```yaml\n(recoveries:\n.*?)\n```", section, flags=re.S)
    assert m, "docs/planners.md: the recoveries example of 'Recoveries' is gone"
    return yaml.safe_load(m.group(1))["recoveries"]


def test_the_planners_doc_recoveries_example_is_a_valid_config_that_keeps_the_contract(tmp_path, registry):
    import yaml

    body = planners_doc_recoveries()
    data = yaml.safe_load((REPO / "configs" / "default.yaml").read_text())
    data["recoveries"] = body
    path = tmp_path / "with-recoveries.yaml"
    path.write_text(yaml.safe_dump(data))
    config = load_config(path, registry)
    assert [spec.name for spec in config.recoveries] == ["escape-margin", "yaw-scan", "back-off"]
    suite = RecoveryContract()
    for spec in config.recoveries:
        make = lambda seed=0, spec=spec: spec.cls(spec.params, Context(seed=seed))  # noqa: E731
        for limits in ("vehicle-defaults", "tight"):
            suite.test_answers_keep_the_limits_and_the_path_rule(make, limits)
        suite.test_it_applies_somewhere(make)
