"""Network faults and properties of the CPG network (eq. 1-6) over its parameter space.

Faults: an oscillator at rest, ``(x, dx/dt) = (0, 0)``, is an equilibrium of eq. (1)-(4)
that never oscillates and is refused when the network is built; an RK4 step so large that
the state overflows is reported by ``run_network``.

Properties (hypothesis, fixed derandomised examples so CI is reproducible), over ranges
around the paper's values A = 0.5, B = 1, eps = 0.2, k = 1:

* outputs stay finite;
* the rhythm generator's amplitude tends to 2A;
* halving the RK4 step changes the state by less than a stated tolerance over a few
  periods (the rhythm generator over the whole range, the network with the smooth
  ``none`` reading near the paper's A and k; see the tests for why not further).
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cpg_mj.network.cpg import CPGNetwork, ideal_state, run_network
from cpg_mj.network.modes import NAMED_MODES, PAPER_MODES, TransitionMatrix
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule
from cpg_mj.util.errors import ParameterError, SimulationFailure

PROPERTY = settings(deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

A_RANGE = (0.2, 1.0)
B_RANGE = (0.5, 2.0)
EPS_RANGE = (0.05, 0.5)
K_RANGE = (0.0, 2.0)


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def state_pairs(n):
    """n bounded (x, dx/dt) pairs in [-1, 1]^2, none at rest."""
    pair = st.tuples(floats(-1.0, 1.0), floats(-1.0, 1.0)).filter(lambda p: abs(p[0]) + abs(p[1]) > 1e-3)
    return st.lists(pair, min_size=n, max_size=n)


# ----------------------------------------------------------------------------- faults
def test_rhythm_generator_at_rest_is_refused_in_params():
    with pytest.raises(ParameterError, match=r"rg_init .*\(0, 0\) is an equilibrium"):
        CPGParams(rg_init=(0.0, 0.0))
    with pytest.raises(ParameterError, match=r"rg_init"):
        CPGParams(rg_init=(0, -0.0))
    CPGParams(rg_init=(0.0, 1e-9))  # anything else is a valid (slow) start


def test_cpg_at_rest_is_refused_in_params():
    with pytest.raises(ParameterError, match=r"cpg_init\[2\] .*CPG3"):
        CPGParams(cpg_init=((0.1, 0.1), (-0.5, 0.3), (0.0, 0.0), (0.7, 0.2)))


@pytest.mark.parametrize("column, who", [(0, "rhythm generator"), (3, "CPG3")])
def test_network_built_at_rest_is_refused(column, who):
    x0, v0 = ideal_state(CPGParams(), NAMED_MODES["walk"])
    x0[column] = v0[column] = 0.0
    with pytest.raises(ParameterError, match=who + r".*\(0, 0\) is an equilibrium"):
        CPGNetwork(CPGParams(), NAMED_MODES["walk"], x0=x0[None], v0=v0[None])


def test_one_network_of_a_batch_at_rest_is_named():
    x0 = np.full((3, 5), 0.2)
    v0 = np.full((3, 5), 0.1)
    x0[2, 0] = v0[2, 0] = 0.0
    with pytest.raises(ParameterError, match=r"network 2: the rhythm generator"):
        CPGNetwork(CPGParams(), list(PAPER_MODES[:3]), x0=x0, v0=v0)
    x0[2, 0] = 1e-12  # just off the equilibrium is accepted
    CPGNetwork(CPGParams(), list(PAPER_MODES[:3]), x0=x0, v0=v0)


def test_rest_is_indeed_an_equilibrium():
    """Why it is refused: forced to (0, 0), the whole network stays exactly there."""
    net = CPGNetwork(CPGParams(), NAMED_MODES["trot"])
    net.x[:] = 0.0
    net.v[:] = 0.0
    net.step(2000)
    assert np.all(net.x == 0) and np.all(net.v == 0)


@pytest.mark.parametrize("dt", [2.0, 3.0, 5.0, 50.0, 1e6])
def test_divergent_step_is_a_simulation_failure(dt):
    with pytest.raises(SimulationFailure, match=rf"diverged at step \d+ \(dt = {dt}\).*reduce dt"):
        run_network(CPGParams(dt=dt), Schedule.constant(NAMED_MODES["trot"]), 500)


def test_huge_amplitude_overflows_into_a_failure_not_a_warning(recwarn):
    with pytest.raises(SimulationFailure):
        run_network(CPGParams(A=1e300), Schedule.constant(NAMED_MODES["trot"]), 50)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


# ------------------------------------------------------------------------- properties
@given(A=floats(*A_RANGE), B=floats(*B_RANGE), eps=floats(*EPS_RANGE), k=floats(*K_RANGE),
       mode=st.sampled_from(PAPER_MODES), reading=st.sampled_from(["none", "symmetric", "upper", "soft"]),
       start=state_pairs(5))
@settings(PROPERTY, max_examples=40)
def test_outputs_stay_finite_and_bounded(A, B, eps, k, mode, reading, start):
    p = CPGParams(A=A, B=B, eps=eps, k=k, dead_zone=reading)
    s = np.array(start)
    net = CPGNetwork(p, mode, x0=s[None, :, 0], v0=s[None, :, 1])
    peak = 0.0
    for _ in range(20):  # 2000 steps of dt = 0.1: 16 to 64 nominal periods
        net.step(100)
        assert net.check_finite().all()
        peak = max(peak, float(np.abs(net.x).max()))
    # van der Pol damping pulls every oscillator back towards amplitude 2A; the phase
    # control only retunes frequencies. 10 is far above anything seen (about 6 at A = 1).
    assert peak < 10.0


RG_ONLY_TAU = 1.0
"""tau for the tests that read only the rhythm generator's state: eq. (4), the rhythm
generator's own equation, has no tau and no input from the CPGs (tau scales dx_R/dt in the
CPGs' targets, eq. 5), so its trajectory is the same bit for bit whatever tau is; giving it
skips measuring tau for every (A, B, eps) drawn (0.1-0.3 s each, pure Python)."""


def amplitude_horizon(A, B, eps, r0, tol):
    """Network time for the rhythm generator to reach amplitude 2A within ``tol``.

    Averaging eq. (4) over a cycle (x ~ r cos(B t)): dr/dt = eps r (A^2 - r^2 / 4), so
    u = r^2 is logistic, u(t) = 4A^2 / (1 + (4A^2 / u0 - 1) exp(-2 eps A^2 t)): growth at
    rate eps A^2 from small r, convergence at 2 eps A^2 near 2A. The relative error of u
    falls below ``tol`` after ln(|4A^2/u0 - 1| / tol) / (2 eps A^2); we wait twice that
    (averaging is only first order in eps) plus 3 periods to measure.
    """
    c = abs(4 * A * A / (r0 * r0) - 1.0)
    return 2.0 * max(math.log(max(c, 1e-12) / tol), 0.0) / (2 * eps * A * A) + 3 * 2 * math.pi / B


@given(nets=st.lists(
    st.tuples(floats(*A_RANGE), floats(*B_RANGE), floats(*EPS_RANGE),
              floats(-1.0, 1.0), floats(-1.0, 1.0)).filter(lambda t: math.hypot(t[3], t[4] / t[1]) >= 0.05),
    min_size=1, max_size=8))
@settings(PROPERTY, max_examples=12)
def test_rhythm_generator_amplitude_tends_to_2A(nets):
    """Amplitude within 2% of 2A once the averaged growth law says it has converged.

    2%: the exact limit cycle of eq. (4) is that of van der Pol's equation with
    mu = 2 eps A^2 / B <= 2 here, whose amplitude is 2A (1 + at most 1%); sampling the
    peak at dt = 0.1 (at least 31 samples per period) costs up to 0.5%.
    Starts have amplitude >= 0.05 so that the horizon stays finite (growth from r0 is
    logarithmic in 1/r0; (0, 0) itself is refused, see above).
    """
    mode = TransitionMatrix(((1, 0),))
    # tau given (RG_ONLY_TAU): only the rhythm generator is read, which tau does not reach
    params = [CPGParams(A=A, B=B, eps=eps, cpg_init=((0.1, 0.1),), tau=RG_ONLY_TAU) for A, B, eps, _, _ in nets]
    x0 = np.array([[x, 0.1] for *_, x, _ in nets])
    v0 = np.array([[v, 0.1] for *_, v in nets])
    horizon = max(amplitude_horizon(A, B, eps, math.hypot(x, v / B), 0.005) for A, B, eps, x, v in nets)
    window = max(3 * 2 * math.pi / B for _, B, *_ in nets)
    net = CPGNetwork(params, mode, x0=x0, v0=v0)
    net.step(int(math.ceil((horizon - window) / 0.1)))
    peak = np.zeros(len(nets))
    for _ in range(int(math.ceil(window / 0.1))):
        net.step()
        peak = np.maximum(peak, np.abs(net.x[:, 0]))
    ratio = peak / np.array([2 * A for A, *_ in nets])
    assert np.all(np.abs(ratio - 1.0) <= 0.02), ratio


def final_state(params, mode, x0, v0, horizon, dt):
    """State after ``horizon`` network time in steps of exactly ``horizon / ceil(horizon / dt)``."""
    n = int(math.ceil(horizon / dt - 1e-9))
    net = CPGNetwork(params.replace(dt=horizon / n), mode, x0=x0[None], v0=v0[None])
    net.step(n)
    return net.x[0].copy(), net.v[0].copy() / params.B


@given(A=floats(*A_RANGE), B=floats(*B_RANGE), eps=floats(*EPS_RANGE),
       x0=floats(-1.0, 1.0), v0=floats(-1.0, 1.0))
@settings(PROPERTY, max_examples=25)
def test_halving_dt_rhythm_generator(A, B, eps, x0, v0):
    """Over 3 nominal periods, dt = 0.1 and 0.05 agree within 5e-3, and RK4 is 4th order.

    Tolerance: RK4's global error is ~ C (B dt)^4 per period; with B dt <= 0.2 the change
    measured over the whole range is at most 1.6e-3 (x and dx/dt / B, amplitudes <= 2.1),
    so 5e-3 leaves a factor 3. A 4th-order method shrinks the change 16-fold when dt
    halves again (13.8 to 16 measured); we ask for at least 8 (order > 3), above a
    round-off floor of 1e-10.
    """
    if abs(x0) + abs(v0) < 1e-3:
        x0 = 0.1
    p = CPGParams(A=A, B=B, eps=eps, k=0.0, cpg_init=((0.1, 0.1),), tau=RG_ONLY_TAU)  # only the RG is read
    mode = TransitionMatrix(((1, 0),))
    xs, vs = np.array([x0, 0.1]), np.array([v0, 0.1])
    horizon = 3 * 2 * math.pi / B
    y = [np.array([a[0], b[0]]) for a, b in (final_state(p, mode, xs, vs, horizon, dt) for dt in (0.1, 0.05, 0.025))]
    e1 = np.abs(y[0] - y[1]).max()
    e2 = np.abs(y[1] - y[2]).max()
    assert e1 < 5e-3
    assert e2 <= e1 / 8 + 1e-10, (e1, e2)


@given(B=floats(*B_RANGE), eps=floats(*EPS_RANGE), mode=st.sampled_from(PAPER_MODES),
       theta=floats(0.0, 2 * math.pi),
       noise=st.lists(floats(-0.05, 0.05), min_size=10, max_size=10))
@settings(PROPERTY, max_examples=30)
def test_halving_dt_network_near_its_limit_cycle(B, eps, mode, theta, noise):
    """The whole network, smooth reading, the paper's A = 0.5 and k = 1, started within
    5% of 2A of its mode's ideal state: dt = 0.1 and 0.05 agree within 0.01 (1% of 2A)
    over 3 nominal periods.

    Tolerance: measured at most 3.3e-3 over B in [0.5, 2], eps in [0.05, 0.5]: a factor
    3 of margin. Why not wider: b_i = k (x_i - X_i) retunes each CPG to B + b_i, up to
    several times B, so far from the paper's A and k (A -> 1, k -> 2) or far from the
    cycle the step is no longer small against the CPG's own period and the transient is
    sensitive enough that halving dt changes the state by more than 2A within 1-3
    periods. The default ``upper`` dead zone switches b_i on discontinuously, which
    makes RK4 first order at each switch; from these same starts it too can move a CPG by
    more than 2A, so it has no pointwise dt tolerance at all (see the report of the
    hardening work); its behaviour is checked in distribution by the lock tests.
    """
    p = CPGParams(B=B, eps=eps, dead_zone="none")
    x0, v0 = ideal_state(p, mode, theta)
    amp = 2 * p.A
    x0 = x0 + amp * np.array(noise[:5])
    v0 = v0 + amp * B * np.array(noise[5:])
    horizon = 3 * 2 * math.pi / B
    (xa, va), (xb, vb) = (final_state(p, mode, x0, v0, horizon, dt) for dt in (0.1, 0.05))
    assert max(np.abs(xa - xb).max(), np.abs(va - vb).max()) < 0.01
