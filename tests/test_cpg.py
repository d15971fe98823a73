"""The network of eq. (1)-(6): limit cycle, locking of the 8 modes, determinism, batching."""

import math

import numpy as np
import pytest

from cpg_mj.network import phase
from cpg_mj.network.cpg import (
    CPGNetwork,
    dead_band_cycles,
    dead_zone,
    ideal_state,
    limit_cycle_state,
    measure_tau,
    run_network,
)
from cpg_mj.network.modes import PAPER_MODES, TransitionMatrix
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.studies.paper import AMPLITUDE_TOL, LOCK_TOL_CYCLES, PERIOD_TOL, steady_state
from cpg_mj.util.errors import ModeError, ParameterError, SimulationFailure

PAPER = CPGParams()


@pytest.fixture(scope="module")
def locks():
    return {r.mode: r for r in steady_state(PAPER)}


@pytest.mark.parametrize("mode", [m.name for m in PAPER_MODES])
def test_mode_locks_to_intended_phases(locks, mode):
    r = locks[mode]
    assert np.all(r.errors <= LOCK_TOL_CYCLES), r.errors


@pytest.mark.parametrize("mode", [m.name for m in PAPER_MODES])
def test_mode_amplitude_is_2A(locks, mode):
    assert np.all(np.abs(locks[mode].amplitude_ratio - 1) <= AMPLITUDE_TOL), locks[mode].amplitude_ratio


@pytest.mark.parametrize("mode", [m.name for m in PAPER_MODES])
def test_mode_period_is_2pi_over_B(locks, mode):
    assert np.all(np.abs(locks[mode].period_ratio - 1) <= PERIOD_TOL), locks[mode].period_ratio


def test_no_dead_zone_does_not_lock():
    # The dead-zone study of docs/network-and-dead-zone.md: without it the paper's parameters do not lock.
    res = steady_state(PAPER.replace(dead_zone="none"))
    assert sum(r.locked for r in res) == 0


def test_rhythm_generator_alone_reaches_amplitude_2A_and_period():
    for A, B in [(0.5, 1.0), (1.0, 2.0), (0.25, 0.5)]:
        p = CPGParams(A=A, B=B)
        rec = run_network(p, Schedule.constant(PAPER_MODES[0]), 6000)
        tail = rec["x_r"][-2000:]
        r = phase.measure(tail[:, None], p.dt)
        assert abs(r.amplitudes[0] / (2 * A) - 1) < 0.01
        assert abs(r.periods[0] / (2 * math.pi / B) - 1) < 0.01


def test_tau_scales_dx_to_the_amplitude_of_x():
    for A, B, eps in [(0.5, 1.0, 0.2), (1.0, 3.0, 0.5)]:
        tau = measure_tau(A, B, eps)
        p = CPGParams(A=A, B=B, eps=eps, dt=0.01)
        rec = run_network(p, Schedule.constant(PAPER_MODES[0]), 20000)
        vmax = rec["dx_r"][-5000:].max()
        assert abs(tau * vmax - 2 * A) < 2e-3 * A
    # the paper's cycle is near-harmonic (2 eps A^2 / B = 0.1): tau is close to 1/B
    assert abs(measure_tau(0.5, 1.0, 0.2) - 1.0) < 0.01


def test_b_is_zero_when_locked_and_dead_zone_acts_per_reading():
    b = np.array([-0.5, -0.3, 0.0, 0.2, 0.3, 0.31, 1.0])
    assert np.array_equal(dead_zone(b, "none", 0.3), b)
    assert np.array_equal(dead_zone(b, "upper", 0.3), [0, 0, 0, 0, 0, 0.31, 1.0])
    assert np.array_equal(dead_zone(b, "symmetric", 0.3), [-0.5, 0, 0, 0, 0, 0.31, 1.0])
    assert np.allclose(dead_zone(b, "soft", 0.3), [-0.2, 0, 0, 0, 0, 0.01, 0.7])
    rec = run_network(PAPER, Schedule.constant(PAPER_MODES[1]), 4000)
    assert np.all(rec["b"][-1000:] == 0.0)  # b_i -> 0 once the phase difference is corrected


def test_phase_error_inside_dead_band_is_not_corrected():
    # Start trot on the limit cycle with CPG2 0.8 of the dead band off its target: b stays 0.
    band = dead_band_cycles(PAPER)
    assert 0.04 < band < 0.05
    trot = PAPER_MODES[1]
    x0, v0 = limit_cycle_state(PAPER, trot)
    net = CPGNetwork(PAPER, trot, x0=x0[None], v0=v0[None])
    # rotate CPG2 by 0.8 * band cycles on its own cycle
    ang = -2 * math.pi * 0.8 * band
    x, v = x0[2], v0[2] / PAPER.B
    net.x[0, 2] = x * math.cos(ang) + v * math.sin(ang)
    net.v[0, 2] = (-x * math.sin(ang) + v * math.cos(ang)) * PAPER.B
    rec = []
    for _ in range(600):
        net.step()
        rec.append(net.phase_control()[0])
    assert np.all(np.array(rec) == 0.0)


def test_same_inputs_same_arrays_bit_for_bit():
    s = parse_schedule("0:bound,1500:mode4,2000:trot")
    a = run_network(PAPER, s, 3000)
    b = run_network(PAPER, s, 3000)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_batch_equals_single_networks():
    modes = list(PAPER_MODES)
    net = CPGNetwork(PAPER, modes)
    net.step(500)
    for j, m in enumerate(modes):
        one = CPGNetwork(PAPER, m)
        one.step(500)
        assert np.array_equal(one.x[0], net.x[j])
        assert np.array_equal(one.v[0], net.v[j])


def test_batch_with_per_network_parameters():
    ps = [CPGParams(B=1.0), CPGParams(B=2.0, dt=0.05)]
    net = CPGNetwork(ps, PAPER_MODES[0])
    assert net.batch == 2
    net.step(3000)
    single = CPGNetwork(ps[1], PAPER_MODES[0])
    single.step(3000)
    assert np.array_equal(net.x[1], single.x[0])


def test_state_round_trip_resumes_bit_for_bit():
    net = CPGNetwork(PAPER, list(PAPER_MODES))
    net.step(100)
    snap = net.get_state()
    net.step(200)
    end = net.x.copy()
    net.set_state(snap)
    net.step(200)
    assert np.array_equal(net.x, end)


def test_live_switch_changes_targets_only():
    net = CPGNetwork(PAPER, PAPER_MODES[0])
    net.step(10)
    x = net.x.copy()
    net.set_modes(PAPER_MODES[1])
    assert np.array_equal(net.x, x)
    assert np.array_equal(net.coeffs[0], PAPER_MODES[1].array)
    with pytest.raises(ModeError):
        net.set_modes(TransitionMatrix(((1, 0), (0, 1))))


def test_general_n_network_runs_and_locks():
    hexa = TransitionMatrix(((1, 0), (-1, 0), (0, 1), (0, -1), (-1, 0), (1, 0)))
    p = CPGParams(cpg_init=((0.1, 0.1), (-0.5, 0.3), (0.3, 0.3), (0.7, 0.2), (0.2, -0.1), (-0.3, 0.0)))
    rec = run_network(p, Schedule.constant(hexa), 5000)
    r = phase.measure(rec["x"][-1000:], p.dt)
    assert rec["x"].shape == (5000, 6)
    assert np.all(r.errors(hexa.intended_lags) <= LOCK_TOL_CYCLES)


def test_ideal_state_places_cpgs_at_intended_lags():
    x0, v0 = ideal_state(PAPER, PAPER_MODES[0])
    assert x0.shape == (5,)
    net = CPGNetwork(PAPER, PAPER_MODES[0], x0=x0[None], v0=v0[None])
    xs = []
    for _ in range(200):
        net.step()
        xs.append(net.outputs[0].copy())
    r = phase.measure(np.array(xs), PAPER.dt)
    assert np.all(r.errors(PAPER_MODES[0].intended_lags) < 0.02)


def test_large_dt_diverges_with_clear_error():
    with pytest.raises(SimulationFailure, match="diverged"):
        run_network(PAPER.replace(dt=5.0), Schedule.constant(PAPER_MODES[0]), 100)


@pytest.mark.parametrize(
    "field,value",
    [("A", 0), ("A", -1), ("B", 0), ("eps", -0.1), ("k", -1), ("dt", 0), ("dt", -0.1),
     ("dt", float("nan")), ("A", float("inf")), ("eps", "abc"), ("dead_zone", "lower"),
     ("dead_zone_width", -0.3), ("tau", 0), ("tau", float("nan")), ("B", True)],
)
def test_invalid_parameter_names_the_field(field, value):
    with pytest.raises(ParameterError, match=field.split("_")[0]):
        CPGParams(**{field: value})


def test_invalid_initial_state_names_the_field():
    with pytest.raises(ParameterError, match=r"cpg_init\[1\]"):
        CPGParams(cpg_init=((0.1, 0.1), (float("nan"), 0.0)))
    with pytest.raises(ParameterError, match="rg_init"):
        CPGParams(rg_init=(0.1,))


def test_initial_state_must_match_matrix_size():
    with pytest.raises(ParameterError, match="cpg_init"):
        CPGNetwork(PAPER, TransitionMatrix(((1, 0), (-1, 0))))


def test_matrix_array_of_wrong_shape_or_values():
    with pytest.raises(ModeError):
        CPGNetwork(PAPER, np.zeros((1, 4, 3)))
    with pytest.raises(ModeError):
        CPGNetwork(PAPER, np.full((1, 4, 2), 2.0))
