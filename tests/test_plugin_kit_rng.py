"""Context.rng: every salt is its own stream, and a stream is reproducible across processes."""

import subprocess
import sys

import numpy as np

from mononav_core.interfaces import Context


def test_salts_sharing_a_long_prefix_give_distinct_streams():
    ctx = Context(seed=7)
    a = ctx.rng("planner-a").integers(0, 2**62, 16)
    b = ctx.rng("planner-b").integers(0, 2**62, 16)
    # The first 8 bytes are identical ("planner-"): the whole salt must count.
    assert not np.array_equal(a, b)
    assert not np.array_equal(ctx.rng("sim-odometry-x").random(8), ctx.rng("sim-odometry-y").random(8))


def test_same_salt_and_seed_repeat_and_seeds_differ():
    assert np.array_equal(Context(seed=3).rng("x").random(8), Context(seed=3).rng("x").random(8))
    assert not np.array_equal(Context(seed=3).rng("x").random(8), Context(seed=4).rng("x").random(8))


def test_stream_is_the_same_in_another_process():
    code = ("from mononav_core.interfaces import Context;"
            "print(Context(seed=11).rng('oracle-depth').integers(0, 2**62, 4).tolist())")
    outs = set()
    for hash_seed in ("1", "2"):  # a differing PYTHONHASHSEED must not matter
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env={"PYTHONHASHSEED": hash_seed, "PATH": "/usr/bin:/bin"})
        outs.add(res.stdout.strip())
    here = str(Context(seed=11).rng("oracle-depth").integers(0, 2**62, 4).tolist())
    assert outs == {here}
