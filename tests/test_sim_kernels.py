"""The compiled per-step kernels give their numpy references' numbers bit for bit: the leg
mapping to controls (NaN and infinite targets refused alike), the actuator sums, the checks
and the record of a chunk; and a whole steered run, with a divergence, is the same with the
kernels turned off and with MuJoCo called through its public rollout."""

import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from cpg_mj.robots.legs import SHAPES, LegMapping, MappingBatch, leg_targets
from cpg_mj.robots.registry import get_robot
from cpg_mj.sim import kernels
from cpg_mj.sim.backends import pairwise_sum, power_stats
from cpg_mj.sim.config import NWARNING


def test_the_kernels_are_the_path_under_test():
    assert kernels.available()  # Numba is a dependency: the compiled path is the one these tests check


def numpy_controls(spec, mapping, x, v, amplitude, omega, ramps, turn, radius_cap=None):
    """Simulation._controls' numpy path: leg_targets, the turn, RobotSpec.ctrl, refusals."""
    hip, knee = leg_targets(mapping, x, v, amplitude, omega, ramps.reshape(-1, 1, 1), radius_cap)
    if turn is not None:
        hip = hip * turn
    c = spec.ctrl(hip, knee)
    bad = ~(np.isfinite(hip).all(axis=-1) & np.isfinite(knee).all(axis=-1) & np.isfinite(c).all(axis=-1))
    c[bad] = spec.neutral_ctrl()
    return c.transpose(1, 0, 2), bad.T


@pytest.mark.parametrize("robot", ["quadruped", "go1"])
def test_the_compiled_controls_equal_the_leg_mapping_and_ctrl(robot):
    spec = get_robot(robot)
    rng = np.random.default_rng(3)
    T, n = 6, 9
    mappings = [LegMapping(hip_amplitude=rng.uniform(0, 1.5), knee_lift=rng.uniform(0, 1.5),
                           duty_factor=rng.uniform(0.05, 0.95), shape=SHAPES[i % 3]) for i in range(n)]
    x = rng.normal(0, 2, (T, n, 4)) * 10.0 ** rng.integers(-8, 3, (T, n, 4))
    v = rng.normal(0, 10, (T, n, 4))
    x[0, 0, 0], x[1, 1, 2], v[2, 2, 1], x[3, 3, 3], v[4, 5, 0] = np.nan, np.inf, -np.inf, 0.0, 0.0
    x[5, 4] = -0.0
    ramps = np.array([0.0, 0.3, 1.0, 1.0, 0.7, 1.0])
    for batch in [MappingBatch.of(mappings)] + [MappingBatch.of([mappings[k]] * n) for k in range(3)]:
        for turn in (None, 1.0 + rng.uniform(-0.5, 0.5, (n, 1)) * np.array([-1.0, 1.0, -1.0, 1.0])):
            for cap in (None, 1.05):
                c, bad = kernels.controls(batch, x, v, 1.8, 6.3, ramps, turn, spec.layout, cap)
                c_ref, bad_ref = numpy_controls(spec, batch, x, v, 1.8, 6.3, ramps, turn, cap)
                assert np.array_equal(bad, bad_ref) and bad.any() and not bad.all()
                assert np.array_equal(c, c_ref)


def test_controls_computed_into_reused_arrays_equal_those_computed_into_new_ones():
    spec = get_robot("quadruped")
    rng = np.random.default_rng(5)
    T, n = 1, 6
    work = kernels.ControlsWork(T, n, spec.layout.nu)
    batches = [MappingBatch.of([LegMapping(shape=SHAPES[(i + k) % 3], duty_factor=0.3 + 0.1 * i) for i in range(n)])
               for k in range(3)]
    for k in range(6):  # the shapes change between calls: nothing of one call may leak into the next
        x, v = rng.normal(0, 2, (T, n, 4)), rng.normal(0, 10, (T, n, 4))
        if k == 3:
            x[0, 2, 1] = np.nan
        args = (batches[k % 3], x, v, 1.8, 6.3, np.array([0.4 + 0.1 * k]), None, spec.layout, (None, 1.05)[k % 2])
        c_new, bad_new = (a.copy() for a in kernels.controls(*args))
        c, bad = kernels.controls(*args, work=work)
        assert c is work.ctrl and np.array_equal(c, c_new) and np.array_equal(bad, bad_new)
        assert bad.any() == (k == 3)


def test_the_compiled_warning_read_equals_numpys():
    rng = np.random.default_rng(2)
    warning = np.zeros((9, NWARNING, 2), dtype=np.int32)
    for rows, raised in ((np.arange(9, dtype=np.int32), False), (np.array([1, 4, 8], dtype=np.int32), True)):
        if raised:
            warning[4, 3, 1], warning[4, 3, 0], warning[0, 1, 1] = 2, 7, 5  # sim 0 is not among the rows
        else:
            warning[:, :, 0] = rng.integers(0, 9, (9, NWARNING))  # the other column is not a counter
        warn, fail = np.full((len(rows), NWARNING), -9, dtype=np.int64), np.zeros(len(rows), dtype=np.int64)
        assert kernels.warnings(warning, rows, warn, fail) == raised
        assert np.array_equal(warn, warning[rows, :, 1]) and (fail == -1).all()


@pytest.mark.parametrize("n", [1, 5, 7, 8, 12, 15, 16, 23, 128, 129, 300])
def test_pairwise_sum_is_numpys_sum_of_a_contiguous_axis(n):
    x = np.random.default_rng(n).normal(size=(50, n)) * 10.0 ** np.random.default_rng(0).integers(-6, 6, (50, n))
    assert np.array_equal(pairwise_sum(x), x.sum(axis=-1))


@pytest.mark.parametrize("sub,nu", [(5, 8), (5, 12), (10, 12), (1, 4), (16, 20)])
def test_the_compiled_power_stats_equal_the_reference_and_numpys_means(sub, nu):
    rng = np.random.default_rng(sub * nu)
    f = rng.normal(size=(4, 3, sub, nu)) * 10.0 ** rng.integers(-3, 3, (4, 3, sub, nu))
    v = rng.normal(size=(4, 3, sub, nu))
    f[0, 0], v[1, 1] = -0.0, 0.0
    ref = power_stats(f, v)
    fv = f * v
    means = (np.abs(fv).sum(axis=-1).mean(axis=-1), fv.mean(axis=-2), (f * f).mean(axis=-2))
    for a, b, c in zip(kernels.power_stats(f, v), ref, means):
        assert np.array_equal(a, b) and np.array_equal(b, c)


STEERED_RUN = """
import sys, numpy as np
from cpg_mj.network.schedule import parse_schedule
from cpg_mj.robots.legs import LegMapping
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim import backends
from cpg_mj.sim.simulation import Simulation
if sys.argv[2] == "public":  # MuJoCo called through Batch.rollout, not its compiled call
    backends.direct = lambda b: False
S = Simulation(SimConfig(seconds=1.2, switch_blend_cycles=0.5), [parse_schedule("0:trot,40:walk,80:bound")] * 4,
               [1, 2, 3, 4], frequencies=[[(0, 2.0), (30, 2.4)]] * 4, max_frequency_hz=3.0,
               mappings=[LegMapping(shape="sine"), LegMapping(duty_factor=0.8), LegMapping(shape="linear"),
                         LegMapping(shape="sine", duty_factor=0.6)],
               kicks=[[(50, np.array([0.3, 0.1, 0]))], [(20, np.array([1e9, 0, 0]))], [], []])
for k in range(30):
    S.run(until=k + 1)
    S.steer_frequencies(np.full(4, 2.0 + 0.05 * (k % 5)))
S.steer(0, turn=0.3)
S.steer(2, frequency_hz=2.7)
S.run()
assert all((call.records is not None) == (sys.argv[2] == "direct") for call in S.backend._calls.values())
np.savez(sys.argv[1], failure=np.array(S.failure), **S.rec.a)
"""


def test_a_steered_run_with_a_divergence_is_the_same_with_the_kernels_off():
    """Per-step frequency steering, a turn, switches with blends, all three hip shapes, a kick and
    a simulation that diverges: every recorded array and failure, kernels on and off, and with
    MuJoCo's compiled rollout called directly or through ``Batch.rollout``."""
    with tempfile.TemporaryDirectory() as d:
        out = {}
        for flag, call in (("0", "direct"), ("1", "direct"), ("1", "public")):
            path = f"{d}/r{flag}{call}.npz"
            subprocess.run([sys.executable, "-c", STEERED_RUN, path, call], check=True, capture_output=True,
                           env={**os.environ, "CPG_MJ_JIT": flag})
            out[flag + call] = dict(np.load(path))
    ref = out["1direct"]
    assert "diverged" in str(ref["failure"][1]) and ref["failure"][0] == ""
    for other in ("0direct", "1public"):
        assert out[other].keys() == ref.keys()
        for k in ref:
            assert np.array_equal(out[other][k], ref[k], equal_nan=ref[k].dtype.kind == "f"), (other, k)
