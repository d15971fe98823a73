"""Tests of cpg_mj.robots.legs: the CPG -> hip/knee mapping."""

import dataclasses
import math

import numpy as np
import pytest

from cpg_mj.robots.legs import SWING_CENTRE, LegMapping, leg_targets, lift_window, linear_hip, oscillator_phase
from cpg_mj.util.errors import ParameterError

AMP = 2.0  # the CPG's 2A
OMEGA = 1.3  # the CPG's B


def cycle(n=4000, amp=AMP, omega=OMEGA, lags=(0.0, 0.5, 0.75, 0.25)):
    """One cycle of ideal CPG signals, shape (n, 4), and the phase of leg 0."""
    s = np.arange(n) / n  # time in cycles
    arg = 2 * np.pi * (s[:, None] - np.asarray(lags)[None, :])
    x = amp * np.cos(arg)
    v = -amp * omega * np.sin(arg)  # dx/dt with dt in units of 1/omega cycles
    return s, x, v


def test_hip_follows_x_exactly():
    mp = LegMapping(hip_amplitude=0.3, shape="sine")
    _, x, v = cycle()
    hip, _ = leg_targets(mp, x, v, AMP, OMEGA)
    np.testing.assert_array_equal(hip, 0.3 * x / AMP)
    hip, _ = leg_targets(mp, x, v, AMP, OMEGA, ramp=0.5)
    np.testing.assert_allclose(hip, 0.15 * x / AMP, rtol=0, atol=1e-15)


def test_hip_does_not_depend_on_v():
    mp = LegMapping(shape="sine")
    x = np.array([0.3, -1.0, 2.0, 0.0])
    h1, _ = leg_targets(mp, x, np.zeros(4), AMP, OMEGA)
    h2, _ = leg_targets(mp, x, np.full(4, 5.0), AMP, OMEGA)
    np.testing.assert_array_equal(h1, h2)


def test_phase_convention():
    # x at its maximum -> 0; falling through zero -> 1/4; minimum -> 1/2; rising -> 3/4.
    x = np.array([1.0, 0.0, -1.0, 0.0])
    v = np.array([0.0, -1.0, 0.0, 1.0]) * OMEGA
    np.testing.assert_allclose(oscillator_phase(x, v, OMEGA), [0.0, 0.25, 0.5, 0.75])


def test_knee_zero_in_stance_and_peaks_mid_swing():
    mp = LegMapping(knee_lift=0.4, duty_factor=0.7, shape="sine")
    s, x, v = cycle()
    hip, knee = leg_targets(mp, x, v, AMP, OMEGA)
    k0 = knee[:, 0]
    # Peak at the maximum forward hip velocity (x rising fastest), equal to knee_lift.
    i = np.argmax(k0)
    assert abs(s[i] - SWING_CENTRE) < 2.0 / len(s)
    assert k0[i] == pytest.approx(0.4, abs=1e-5)
    dhip = np.gradient(hip[:, 0])
    assert np.argmax(dhip) == pytest.approx(i, abs=2)
    # Zero while the hip pushes back (stance), in particular over the whole backward half.
    backward = dhip < 0
    assert np.all(k0[backward] == 0.0)
    assert np.all(k0 >= 0.0)
    # Lifted only while the hip moves forward.
    assert np.all(dhip[k0 > 0] > 0)


@pytest.mark.parametrize("duty", [0.55, 0.6, 0.7, 0.8, 0.9])
def test_duty_factor_is_fraction_of_cycle_with_zero_lift(duty):
    mp = LegMapping(duty_factor=duty, knee_lift=0.5)
    _, x, v = cycle(n=20000)
    _, knee = leg_targets(mp, x, v, AMP, OMEGA)
    down = np.mean(knee == 0.0, axis=0)
    np.testing.assert_allclose(down, duty, atol=2e-4)


def test_window_is_smooth_raised_cosine():
    w = 0.3
    phase = np.array([SWING_CENTRE, SWING_CENTRE + w / 4, SWING_CENTRE - w / 4,
                      SWING_CENTRE + w / 2, SWING_CENTRE - w / 2 - 1e-9])
    np.testing.assert_allclose(lift_window(phase, 1 - w), [1.0, 0.5, 0.5, 0.0, 0.0], atol=1e-7)
    # Continuous: no jump anywhere on a fine grid.
    p = np.linspace(0, 1, 100001)
    assert np.max(np.abs(np.diff(lift_window(p, 1 - w)))) < 1e-3


def test_lift_window_wraps_around_phase_one():
    # Centre 0.75 and width 0.6 puts the window over [0.45, 1.05): 0.02 is inside.
    assert lift_window(np.array([0.02]), 0.4)[0] > 0.0
    assert lift_window(np.array([0.4]), 0.4)[0] == 0.0


def test_ramp_zero_gives_zero_offsets():
    _, x, v = cycle()
    hip, knee = leg_targets(LegMapping(), x, v, AMP, OMEGA, ramp=0.0)
    assert np.all(hip == 0.0) and np.all(knee == 0.0)


def test_ramp_array_broadcasts_per_sample():
    _, x, v = cycle(n=100)
    ramp = np.linspace(0, 1, 100)[:, None]
    hip, knee = leg_targets(LegMapping(), x, v, AMP, OMEGA, ramp=ramp)
    full_hip, full_knee = leg_targets(LegMapping(), x, v, AMP, OMEGA)
    np.testing.assert_allclose(hip, ramp * full_hip)
    np.testing.assert_allclose(knee, ramp * full_knee)
    assert hip[0].tolist() == [0.0] * 4


def test_batching_shapes():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 5, 4))
    v = rng.normal(size=(7, 5, 4))
    hip, knee = leg_targets(LegMapping(), x, v, AMP, OMEGA, ramp=rng.uniform(size=(7, 5, 1)))
    assert hip.shape == knee.shape == (7, 5, 4)
    # Batched equals one-at-a-time.
    h1, k1 = leg_targets(LegMapping(), x[3, 2], v[3, 2], AMP, OMEGA, ramp=1.0)
    h2, k2 = leg_targets(LegMapping(), x, v, AMP, OMEGA)
    np.testing.assert_array_equal(h2[3, 2], h1)
    np.testing.assert_array_equal(k2[3, 2], k1)
    hip, knee = leg_targets(LegMapping(), np.zeros(4), np.zeros(4), AMP, OMEGA)
    assert hip.shape == knee.shape == (4,)


def test_knee_depends_on_phase_not_amplitude():
    # Same phase at a smaller oscillation gives the same lift (the window reads the phase).
    mp = LegMapping()
    _, x, v = cycle(n=400)
    _, k_big = leg_targets(mp, x, v, AMP, OMEGA)
    _, k_small = leg_targets(mp, 0.1 * x, 0.1 * v, AMP, OMEGA)
    np.testing.assert_allclose(k_small, k_big, atol=1e-12)


def test_defaults_and_frozen():
    mp = LegMapping()
    assert 0 < mp.duty_factor < 1 and mp.hip_amplitude > 0 and mp.knee_lift > 0
    assert mp.swing_fraction == pytest.approx(1 - mp.duty_factor)
    with pytest.raises(dataclasses.FrozenInstanceError):
        mp.hip_amplitude = 1.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("hip_amplitude", -0.1),
        ("hip_amplitude", math.nan),
        ("hip_amplitude", math.inf),
        ("hip_amplitude", 2.0),
        ("hip_amplitude", "0.3"),
        ("knee_lift", -0.01),
        ("knee_lift", math.nan),
        ("knee_lift", 3.0),
        ("knee_lift", None),
        ("duty_factor", 0.0),
        ("duty_factor", 1.0),
        ("duty_factor", -0.5),
        ("duty_factor", math.nan),
        ("duty_factor", True),
    ],
)
def test_invalid_field_raises_parameter_error_naming_it(field, value):
    with pytest.raises(ParameterError, match=field):
        LegMapping(**{field: value})


@pytest.mark.parametrize("name, kw", [("amplitude", {"amplitude": 0.0}),
                                      ("amplitude", {"amplitude": math.nan}),
                                      ("omega", {"omega": -1.0})])
def test_invalid_scales_raise(name, kw):
    args = {"amplitude": AMP, "omega": OMEGA, **kw}
    with pytest.raises(ParameterError, match=name):
        leg_targets(LegMapping(), np.zeros(4), np.zeros(4), **args)


# ------------------------------------------------------------------ the phase-warped hip
def _cycle(mapping, n=2000):
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    x = np.cos(th)[:, None] * np.ones(4)
    v = -np.sin(th)[:, None] * np.ones(4)
    return leg_targets(mapping, x, v, 1.0, 1.0)


@pytest.mark.parametrize("duty", [0.5, 0.6, 0.75, 0.85])
def test_the_warped_hip_retracts_over_the_duty_factor_and_lifts_only_in_swing(duty):
    hip, knee = _cycle(LegMapping(duty_factor=duty, shape="warped"))
    dh = np.diff(np.concatenate([hip[:, 0], hip[:1, 0]]))
    assert np.mean(dh < 0) == pytest.approx(duty, abs=2e-3)  # stance: the foot moves back for d T
    assert np.mean(knee[:, 0] > 0) == pytest.approx(1 - duty, abs=2e-3)  # lifted only in swing
    assert np.all(knee[dh < 0, 0] == 0)  # never lifted while retracting
    assert hip.max() == pytest.approx(0.25, abs=1e-4) and hip.min() == pytest.approx(-0.25, abs=1e-4)
    # smooth at the switches: the slope changes by a small fraction of its largest value per sample
    assert np.abs(np.diff(dh)).max() < 0.02 * np.abs(dh).max()


@pytest.mark.parametrize("duty", [0.5, 0.7, 0.85])
def test_the_linear_hip_sweeps_back_at_a_constant_speed_over_the_stance(duty):
    n = 4000
    hip, knee = _cycle(LegMapping(duty_factor=duty, shape="linear"), n)
    phase = np.arange(n) / n
    h = hip[:, 0] / 0.25
    stance = phase < duty
    # the stance is the straight line from +1 (foot forward at touchdown) to -1
    assert np.allclose(h[stance], 1.0 - 2.0 * phase[stance] / duty, atol=1e-9)
    assert np.all(knee[stance, 0] == 0) and np.all(knee[phase > duty + 1e-3, 0] > 0)
    # the swing brings it forward again, C1 at both switches, overshooting only a little
    eps, v = 1e-7, -2.0 / duty
    for at in (duty, 1.0):  # the slope just after each switch is the stance's
        assert (linear_hip(at + eps, duty) - linear_hip(at, duty)) / eps == pytest.approx(v, rel=1e-4)
    assert linear_hip(1.0 - eps, duty) == pytest.approx(1.0 + eps * 2.0 / duty, abs=1e-9)
    dh = np.diff(np.concatenate([h, h[:1]]))
    assert np.abs(np.diff(dh)).max() < 0.05 * np.abs(dh).max()
    assert 1.0 < h.max() < 1.0 + 0.6 * (1 - duty) and -1.0 - 0.6 * (1 - duty) < h.min() <= -1.0 + 1e-9


def test_the_sine_hip_is_the_symmetric_sinusoid_whatever_the_duty_factor():
    for duty in (0.6, 0.85):
        hip, knee = _cycle(LegMapping(duty_factor=duty, shape="sine"))
        dh = np.diff(np.concatenate([hip[:, 0], hip[:1, 0]]))
        assert np.mean(dh < 0) == pytest.approx(0.5, abs=2e-3)  # half the cycle, not the duty factor
        assert np.mean(knee[:, 0] > 0) == pytest.approx(1 - duty, abs=2e-3)


def test_the_default_shape_is_the_warped_hip():
    assert LegMapping().shape == "warped"


def test_an_unknown_shape_is_refused():
    with pytest.raises(ParameterError, match="mapping.shape must be one of sine, warped, linear"):
        LegMapping(shape="square")


@pytest.mark.parametrize("shape", ["warped", "linear"])
def test_a_radius_cap_holds_a_swollen_cpgs_hip_at_the_cap_and_leaves_a_smaller_one(shape):
    mp = LegMapping(hip_amplitude=0.3, shape=shape)
    _, x, v = cycle(n=400)
    free, _ = leg_targets(mp, x, v, AMP, OMEGA)
    big, _ = leg_targets(mp, 1.3 * x, 1.3 * v, AMP, OMEGA)
    np.testing.assert_allclose(big, 1.3 * free, rtol=1e-12, atol=1e-15)  # uncapped: the swell reaches the hip
    capped, _ = leg_targets(mp, 1.3 * x, 1.3 * v, AMP, OMEGA, radius_cap=1.1)
    np.testing.assert_allclose(capped, 1.1 * free, rtol=1e-12, atol=1e-15)
    small, _ = leg_targets(mp, 0.9 * x, 0.9 * v, AMP, OMEGA, radius_cap=1.1)
    np.testing.assert_array_equal(small, leg_targets(mp, 0.9 * x, 0.9 * v, AMP, OMEGA)[0])


def test_the_sine_hip_is_the_cpg_output_whatever_the_cap():
    mp = LegMapping(hip_amplitude=0.3, shape="sine")
    _, x, v = cycle(n=400)
    np.testing.assert_array_equal(leg_targets(mp, 1.3 * x, 1.3 * v, AMP, OMEGA, radius_cap=1.0)[0],
                                  leg_targets(mp, 1.3 * x, 1.3 * v, AMP, OMEGA)[0])
