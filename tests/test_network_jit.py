"""The compiled RK4 loop gives the numpy loop's numbers bit for bit, and the pipeline's
chunked, threaded controls give the numbers computed one step at a time."""


import numpy as np
import pytest

from cpg_mj.network import jit
from cpg_mj.network.cpg import CPGNetwork
from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.network.params import CPGParams


def _pair(params, modes, rng):
    n = len(modes)
    x0 = rng.normal(0.0, 0.6, (n, 5))
    v0 = rng.normal(0.0, 1.0, (n, 5))
    return CPGNetwork(params, modes, x0=x0, v0=v0), CPGNetwork(params, modes, x0=x0, v0=v0)


@pytest.mark.parametrize("dead_zone", ["upper", "none"])
def test_the_compiled_loop_equals_numpy_bit_for_bit(dead_zone):
    rng = np.random.default_rng(7)
    params = [CPGParams(dead_zone=dead_zone, k=float(k), eps=float(e), dt=float(d))
              for k, e, d in zip(rng.uniform(0.2, 2, 12), rng.uniform(0.1, 1, 12), rng.uniform(0.02, 0.1, 12))]
    modes = [PAPER_MODES[i % 8] for i in range(12)]
    a, b = _pair(params, modes, rng)
    a.dt = a.dt * rng.uniform(0.5, 1.5, a.dt.shape)  # every network its own step, as a speed loop gives
    b.dt = a.dt.copy()
    fast = jit.kernel(dead_zone)
    for nsteps in (1, 3, 250):
        x, v = a.x.copy(), a.v.copy()
        fast(x, v, np.ascontiguousarray(a.dt), nsteps, a._c1, a._c2tau, *a._columns, jit.ZONES[dead_zone],
             *a._no_samples)
        a.x, a.v = x, v
        b.x, b.v = b._rk4(b.x, b.v, b.dt, nsteps)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    assert np.isfinite(a.x).all() and np.abs(a.x).max() > 0.1  # it moved, and stayed finite


@pytest.mark.parametrize("compiled", [True, False])
def test_sampling_a_chunk_gives_the_numbers_of_stepping_it_one_step_at_a_time(compiled):
    """``sample`` (outputs, step, finite check, T times in one call) against those calls in
    turn, with one network blowing up halfway (its finite flag must turn False on time)."""
    rng = np.random.default_rng(3)
    params = [CPGParams(dt=float(d)) for d in rng.uniform(0.02, 0.1, 6)]
    params[2] = CPGParams(dt=0.05, eps=5.0)  # network 2 diverges after a few steps
    modes = [PAPER_MODES[i % 8] for i in range(6)]
    a, b = _pair(params, modes, rng)
    for net in (a, b):
        net.x[2], net.v[2] = 3.0, 5.0
    if not compiled:
        a._kernel = None
    T, sub = 12, 2
    xs, vs, finite = np.empty((T, 6, 4)), np.empty((T, 6, 4)), np.empty((6, T), dtype=bool)
    with np.errstate(all="ignore"):
        a.sample(T, sub, xs, vs, finite)
        for t in range(T):
            assert np.array_equal(xs[t], b.outputs, equal_nan=True) and np.array_equal(vs[t], b.velocities,
                                                                                       equal_nan=True)
            b.step(sub)
            assert np.array_equal(finite[:, t], b.check_finite())
    assert np.array_equal(a.x, b.x, equal_nan=True) and np.array_equal(a.v, b.v, equal_nan=True)
    assert np.array_equal(a.steps, b.steps) and a.steps[0] == T * sub
    assert finite[0].all() and finite[2, 0] and not finite[2, -1]  # the blow-up is flagged, the rest are not


def test_a_blow_up_is_the_same_in_both_loops():
    """A network driven far off its cycle overflows the same way (inf and NaN where numpy has them)."""
    p = CPGParams(dt=0.5, eps=5.0)
    a = CPGNetwork(p, [PAPER_MODES[0]], x0=np.full((1, 5), 40.0), v0=np.full((1, 5), 90.0))
    b = CPGNetwork(p, [PAPER_MODES[0]], x0=np.full((1, 5), 40.0), v0=np.full((1, 5), 90.0))
    a.step(40)
    with np.errstate(all="ignore"):
        b.x, b.v = b._rk4(b.x, b.v, b.dt, 40)
    assert not np.isfinite(a.x).all()
    assert np.array_equal(a.x, b.x, equal_nan=True) and np.array_equal(a.v, b.v, equal_nan=True)


def test_other_dead_zone_readings_use_numpy():
    assert jit.kernel("symmetric") is None and jit.kernel("soft") is None
