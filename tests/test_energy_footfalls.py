"""Honest energy (positive, absolute, electrical) and footfall gait measures."""

import math

import numpy as np
import pytest

from cpg_mj.metrics.footfalls import classify, debounce, footfall_measures
from cpg_mj.metrics.measures import compute_metrics
from cpg_mj.metrics.physics import work
from cpg_mj.network.modes import NAMED_MODES
from cpg_mj.robots.motor import MotorModel, electrical_energy, positive_work
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.util.errors import ParameterError


def _contact(lags, duty, period=0.5, seconds=4.0, dt=0.01):
    t = np.arange(0, seconds, dt)
    ph = (t[:, None] / period - np.asarray(lags)[None, :]) % 1.0
    return t, ph < duty


@pytest.mark.parametrize("lags, duty, name", [
    ((0, 0.5, 0.5, 0.0), 0.7, "walking trot"),
    ((0, 0.5, 0.75, 0.25), 0.7, "lateral-sequence walk"),
    ((0, 0.5, 0.25, 0.75), 0.7, "diagonal-sequence walk"),
    ((0, 0.5, 0.0, 0.5), 0.4, "running pace"),
    ((0, 0.0, 0.5, 0.5), 0.4, "bound"),
    ((0, 0.2, 0.55, 0.75), 0.4, "gallop"),
])
def test_footfalls_give_the_lags_and_hildebrand_class_of_a_synthetic_gait(lags, duty, name):
    t, c = _contact(lags, duty)
    ff = footfall_measures(t, c, 0.5, lags, 0.01)
    assert ff.gait_class == name
    assert ff.walking == (duty > 0.5)
    assert ff.footfall_error_cycles < 0.021
    assert ff.hind_duty_factor == pytest.approx(duty, abs=0.02)
    # against another mode's lags, the error is large
    other = (0, 0.25, 0.25, 0.25)
    assert footfall_measures(t, c, 0.5, other, 0.01).footfall_error_cycles > 0.2


def test_a_bounce_is_not_a_touchdown():
    t, c = _contact((0, 0.5, 0.75, 0.25), 0.7)
    bounced = c.copy()
    bounced[5:7, 0] = False  # LF lifts for 2 samples just after touching down
    assert debounce(bounced, 7)[:, 0].tolist() == c[:, 0].tolist()
    ff = footfall_measures(t, bounced, 0.5, (0, 0.5, 0.75, 0.25), 0.01)
    assert ff.footfall_error_cycles < 0.021


def test_classify_undetermined_without_touchdowns():
    assert classify((0, math.nan, 0.5, 0.0), 0.7)[2] == "undetermined"


def test_positive_work_and_electrical_energy_of_known_power():
    t = np.linspace(0, 1, 101)
    p = np.stack([np.full_like(t, 2.0), np.full_like(t, -1.0)], axis=1)  # one driving, one braking
    f2 = np.stack([np.full_like(t, 4.0), np.full_like(t, 1.0)], axis=1)
    assert positive_work(t, p) == pytest.approx(2.0)
    assert work(t, np.abs(p).sum(axis=1)) == pytest.approx(3.0)
    m = MotorModel(torque_constant_nm_per_a=0.5, winding_resistance_ohm=1.0, gear_ratio=2.0)  # R/(N kt)^2 = 1
    # actuator 1: 2 + 4 = 6 W; actuator 2: -1 + 1 = 0 W (no regeneration: clipped at 0)
    assert electrical_energy(t, p, f2, m) == pytest.approx(6.0)
    assert electrical_energy(t, p, f2, MotorModel(winding_resistance_ohm=0.0)) == pytest.approx(2.0)
    with pytest.raises(ParameterError, match="gear_ratio"):
        MotorModel(gear_ratio=0)


def test_recorded_actuator_power_matches_the_absolute_power_and_orders_the_energies():
    rec = simulate(SimConfig(seconds=3.0), [NAMED_MODES["trot"]], [0])[0]
    # sum_j |mean f v| <= mean sum_j |f v| (equal when no sign change within a control step)
    assert np.all(np.abs(rec.actuator_power).sum(axis=1) <= rec.power + 1e-9)
    assert np.abs(rec.actuator_power).sum() > 0.9 * rec.power.sum()
    m = compute_metrics(rec, intended_lags=NAMED_MODES["trot"], standing_height=rec.standing_height,
                        hip_height=rec.hip_height, settle=1.0)
    assert 0 < m.positive_work_j < m.work_j < m.electrical_energy_j
    assert m.cot_positive < m.cot < m.cot_electrical
    assert m.gait_class == "walking trot"


def test_a_foot_that_lands_twice_per_cycle_counts_two_touchdowns_and_the_longer_contact_is_the_footfall():
    lags = (0, 0.5, 0.5, 0.0)
    t, c = _contact(lags, 0.5)
    # LF also taps the ground briefly 0.2 cycles after lifting off (gaps longer than a bounce)
    ph = (t / 0.5) % 1.0
    c[:, 0] |= (ph > 0.7) & (ph < 0.74)
    ff = footfall_measures(t, c, 0.5, lags, 0.01)
    assert ff.touchdowns_per_cycle[0] == pytest.approx(2.0, abs=0.3)
    assert ff.touchdowns_per_cycle[1] == pytest.approx(1.0, abs=0.3)
    assert ff.footfall_error_cycles < 0.03  # within 1.5 samples (a sample is 0.02 cycles)


def test_a_walk_whose_feet_trot_scores_low_on_gait():
    """At duty 0.85 the sine hip's walk tracks walk phases at the hips while its feet trot:
    the gait term reads the feet."""
    import cpg_mj

    r = cpg_mj.evaluate("quadruped", modes=["walk"], seconds=10, seeds=1,
                        mapping=cpg_mj.LegMapping(duty_factor=0.85, shape="sine"))
    row = r.table[0]
    assert row["phase_error_cycles"] < 0.05  # the hips do what the network says
    assert "trot" in row["gait_class"] and row["footfall_error_cycles"] > 0.25  # the feet trot
    assert row["gait"] < 0.5


def test_walk_reports_the_same_footfall_lags_at_two_knee_lifts():
    """With the sine hip the fore feet land twice per cycle and the touchdown that counts
    flips with the knee lift (lags move by about 0.4 cycles); with the default hip each foot
    lands once per cycle and the lags stay put."""
    import cpg_mj

    lags = []
    for kl in (0.4, 0.55):
        r = cpg_mj.evaluate("quadruped", modes=["walk"], seconds=10, seeds=1, mapping={"knee_lift": kl})
        row = r.table[0]
        assert all(abs(x - 1.0) <= 0.1 for x in row["touchdowns_per_cycle"]), row["touchdowns_per_cycle"]
        lags.append(row["touchdown_lags"])
    from cpg_mj.metrics.footfalls import circ_dist

    assert max(circ_dist(a, b) for a, b in zip(*lags)) <= 0.02, lags
