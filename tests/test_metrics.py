"""Tests of cpg_mj.metrics.measures on synthetic recordings with hand-computed answers."""

import json
import math

import numpy as np
import pytest

from cpg_mj.metrics import measures as M
from cpg_mj.metrics import physics as P
from cpg_mj.network.modes import NAMED_MODES
from cpg_mj.util.errors import ParameterError

DT = 0.01
T_END = 12.0  # samples at 0, 0.01, ..., 11.99; window t >= 2 has 1000 samples
STAND = 0.30  # standing height, m
HIP = 0.30  # hip height, m
MASS = 10.0
WALK_LAGS = NAMED_MODES["walk"].intended_lags  # (0, 0.5, 0.75, 0.25)


def qmul(a, b):
    """Hamilton product of (w, x, y, z) quaternions (written out for the tests)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def q_axis(axis, angle_deg):
    """Quaternion of a rotation by ``angle_deg`` about world axis 'x', 'y' or 'z'."""
    h = math.radians(angle_deg) / 2
    q = np.array([math.cos(h), 0.0, 0.0, 0.0])
    q["xyz".index(axis) + 1] = math.sin(h)
    return q


def make_rec(speed=0.3, heading_deg=0.0, quat=None, power=50.0, lags=WALK_LAGS, freq=2.0):
    """A steadily walking body: position along ``heading`` at ``speed``, level torso,
    hip sines at ``freq`` lagging LF by ``lags`` cycles, constant ``power``."""
    n = int(round(T_END / DT))
    t = np.arange(n) * DT
    h = math.radians(heading_deg)
    pos = np.stack([speed * t * math.cos(h), speed * t * math.sin(h), np.full(n, STAND)], axis=1)
    q = q_axis("z", heading_deg) if quat is None else quat
    hip = np.stack([0.2 + 0.3 * np.sin(2 * np.pi * (freq * t - lag)) for lag in lags], axis=1)
    idx = np.arange(n)
    contact = np.stack([(idx % 50) < 35, (idx % 50) >= 25, np.ones(n, bool), np.zeros(n, bool)], 1)
    return {
        "t": t,
        "torso_pos": pos,
        "torso_quat": np.tile(q, (n, 1)),
        "torso_up": np.ones(n),
        "hip_angle": hip,
        "foot_contact": contact,
        "power": np.full(n, float(power)),
        "mass": MASS,
        "failure": "",
        "failure_time": math.nan,
    }


def compute(rec, **kw):
    kw.setdefault("intended_lags", WALK_LAGS)
    return M.compute_metrics(rec, standing_height=STAND, hip_height=HIP, **kw)


# ---------------------------------------------------------------------------- speed


def test_speed_along_x():
    m = compute(make_rec(speed=0.3))
    assert m.duration_s == pytest.approx(9.99)
    assert m.forward_speed_mps == pytest.approx(0.3)
    assert m.forward_distance_m == pytest.approx(0.3 * 9.99)
    assert m.lateral_drift_m == pytest.approx(0.0, abs=1e-12)
    assert m.heading_change_deg == pytest.approx(0.0, abs=1e-9)
    assert m.froude == pytest.approx(0.3**2 / (9.81 * HIP))
    assert m.advancing and m.upright and m.fell_at is None and m.fall_reason == ""


def test_speed_along_rotated_heading():
    m = compute(make_rec(speed=0.3, heading_deg=40.0))
    assert m.forward_speed_mps == pytest.approx(0.3)
    assert m.lateral_drift_m == pytest.approx(0.0, abs=1e-12)
    assert m.heading_change_deg == pytest.approx(0.0, abs=1e-9)
    # the same path seen by a robot pointing along +x is off to the left
    rec = make_rec(speed=0.3, heading_deg=40.0)
    rec["torso_quat"][:] = [1, 0, 0, 0]
    m2 = compute(rec)
    assert m2.forward_speed_mps == pytest.approx(0.3 * math.cos(math.radians(40)))
    assert m2.lateral_drift_m == pytest.approx(0.3 * 9.99 * math.sin(math.radians(40)))


def test_lateral_drift_sign_and_heading_change():
    rec = make_rec(speed=0.3)
    rec["torso_pos"][:, 1] = -0.05 * rec["t"]  # drifting to the right
    yaw = np.linspace(0.0, 30.0, rec["t"].size)
    rec["torso_quat"] = np.array([q_axis("z", a) for a in yaw])
    m = compute(rec)
    assert m.lateral_drift_m == pytest.approx(-0.05 * 9.99)
    assert m.heading_change_deg == pytest.approx(30.0)


def test_heading_change_wraps():
    rec = make_rec(speed=0.0)
    rec["torso_quat"][:] = q_axis("z", 170.0)
    rec["torso_quat"][-1] = q_axis("z", -170.0)
    assert compute(rec).heading_change_deg == pytest.approx(20.0)
    assert P.wrap_deg(180.0) == 180.0 and P.wrap_deg(-180.0) == 180.0
    assert P.wrap_deg(190.0) == pytest.approx(-170.0)


# ---------------------------------------------------------------------------- energy


def test_constant_power_work_and_cot():
    m = compute(make_rec(speed=0.3, power=50.0))
    assert m.work_j == pytest.approx(50.0 * 9.99)
    assert m.mean_power_w == pytest.approx(50.0)
    assert m.cot == pytest.approx(50.0 * 9.99 / (MASS * 9.81 * 0.3 * 9.99))


def test_constant_50w_for_10s_is_500j():
    t = np.linspace(0.0, 10.0, 1001)
    assert P.work(t, np.full_like(t, 50.0)) == pytest.approx(500.0)
    assert P.cost_of_transport(500.0, 10.0, 2.0, 10.0) == pytest.approx(500.0 / (10 * 9.81 * 2))


def test_sine_power_work():
    rec = make_rec(speed=0.3)
    w = 2 * np.pi * 0.3
    rec["power"] = 50 + 20 * np.sin(w * rec["t"])
    a, b = 2.0, 11.99
    exact = 50 * (b - a) + 20 / w * (math.cos(w * a) - math.cos(w * b))
    m = compute(rec)
    assert m.work_j == pytest.approx(exact, abs=1e-3)
    assert m.cot == pytest.approx(exact / (MASS * 9.81 * 0.3 * (b - a)), rel=1e-6)


@pytest.mark.parametrize("speed", [0.0, -0.2, 0.0005])
def test_not_advancing_cot_is_inf(speed):
    # 0.0005 m/s over 9.99 s is 5 mm: below the 1 cm threshold
    m = compute(make_rec(speed=speed))
    assert m.cot == math.inf
    assert not m.advancing


def test_cost_of_transport_thresholds():
    assert P.cost_of_transport(10.0, 1.0, 0.01, 1.0) == math.inf  # d <= 1 cm
    assert P.cost_of_transport(10.0, 1.0, 0.02, 100.0) == math.inf  # 2e-4 m/s
    assert P.cost_of_transport(10.0, 1.0, 0.02, 1.0) == pytest.approx(10 / (9.81 * 0.02))
    assert math.isnan(P.cost_of_transport(math.nan, 1.0, 1.0, 1.0))


# ---------------------------------------------------------------------------- stability


def test_constant_roll_5_deg():
    m = compute(make_rec(quat=q_axis("x", 5.0)))
    assert m.roll_rms_deg == pytest.approx(5.0)
    assert m.pitch_rms_deg == pytest.approx(0.0, abs=1e-9)


def test_roll_is_about_body_forward_axis_under_a_heading():
    q = qmul(q_axis("z", 60.0), q_axis("x", 5.0))  # heading 60 deg, then rolled 5 deg
    m = compute(make_rec(heading_deg=60.0, quat=q))
    assert m.roll_rms_deg == pytest.approx(5.0)
    assert m.pitch_rms_deg == pytest.approx(0.0, abs=1e-9)
    assert m.forward_speed_mps == pytest.approx(0.3)


def test_pitch_and_rms_of_oscillation():
    rec = make_rec()
    amp = 4.0
    ang = amp * np.sin(2 * np.pi * 2.0 * rec["t"])
    rec["torso_quat"] = np.array([q_axis("y", a) for a in ang])
    m = compute(rec)
    assert m.pitch_rms_deg == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert m.roll_rms_deg == pytest.approx(0.0, abs=1e-9)


def test_torso_up_and_height_stats():
    rec = make_rec()
    rec["torso_up"][500:] = 0.9  # t >= 5.00: 700 of the 1000 window samples
    rec["torso_pos"][:, 2] = STAND + np.where(np.arange(rec["t"].size) % 2 == 0, 0.01, -0.01)
    m = compute(rec)
    assert m.min_torso_up == pytest.approx(0.9)
    assert m.mean_torso_up == pytest.approx(1.0 - 0.1 * 0.7)
    assert m.height_std_m == pytest.approx(0.01)
    assert m.height_range_m == pytest.approx(0.02)


# ---------------------------------------------------------------------------- falls


def test_fall_by_torso_up():
    rec = make_rec()
    rec["torso_up"][rec["t"] >= 3.2 - 1e-9] = 0.6
    m = compute(rec)
    assert not m.upright
    assert m.fell_at == pytest.approx(3.2)
    assert "torso_up" in m.fall_reason


def test_fall_during_ramp_in_counts():
    rec = make_rec()
    rec["torso_up"][(rec["t"] > 0.5) & (rec["t"] < 0.6)] = 0.5
    m = compute(rec)
    assert not m.upright and m.fell_at == pytest.approx(0.51)


def test_torso_up_at_threshold_is_not_a_fall():
    rec = make_rec()
    rec["torso_up"][:] = 0.7
    assert compute(rec).upright


def test_fall_by_height():
    rec = make_rec()
    rec["torso_pos"][rec["t"] >= 5.0 - 1e-9, 2] = 0.14  # < 0.5 * 0.30
    m = compute(rec)
    assert not m.upright and m.fell_at == pytest.approx(5.0)
    assert "height" in m.fall_reason
    rec["torso_pos"][:, 2] = 0.16
    assert compute(rec).upright


def test_custom_fall_rule():
    rec = make_rec()
    rec["torso_up"][:] = 0.8
    assert compute(rec).upright
    m = compute(rec, fall=P.FallRule(min_up=0.9))
    assert not m.upright and m.fell_at == 0.0


def test_recorded_failure_counts_as_fallen():
    rec = make_rec()
    rec["failure"] = "mjWARN_BADQACC: simulation diverged"
    rec["failure_time"] = 4.5
    m = compute(rec)
    assert not m.upright
    assert m.fell_at == 4.5
    assert m.fall_reason == "mjWARN_BADQACC: simulation diverged"


def test_failure_before_window_gives_nan_metrics_not_an_error():
    rec = {k: (v[:100] if isinstance(v, np.ndarray) else v) for k, v in make_rec().items()}
    rec["failure"] = "diverged"
    rec["failure_time"] = 0.99
    m = compute(rec)
    assert not m.upright and m.fell_at == 0.99
    assert math.isnan(m.forward_speed_mps) and math.isnan(m.cot)


def test_fall_rule_validation():
    with pytest.raises(ParameterError, match="min_up"):
        P.FallRule(min_up=2.0)
    with pytest.raises(ParameterError, match="min_height_ratio"):
        P.FallRule(min_height_ratio=-0.1)
    rule = P.FallRule()
    assert list(rule.fallen([1.0, 0.69, np.nan, 1.0], [0.3, 0.3, 0.3, 0.1], 0.3)) == [
        False, True, True, True
    ]


# ---------------------------------------------------------------------------- non-finite


def test_nan_hip_is_flagged_and_gait_stays_nan():
    rec = make_rec()
    rec["hip_angle"][600, 2] = np.nan
    m = compute(rec)
    assert not m.upright
    assert m.fell_at == pytest.approx(6.0)
    assert "hip_angle" in m.fall_reason
    assert math.isnan(m.phase_error_cycles)
    assert all(math.isnan(v) for v in m.phase_lags)


def test_nan_power_gives_nan_cot_not_a_number():
    rec = make_rec()
    rec["power"][700] = np.nan
    m = compute(rec)
    assert not m.upright and "power" in m.fall_reason
    assert math.isnan(m.work_j) and math.isnan(m.cot)


def test_nan_position_and_contact():
    rec = make_rec()
    rec["torso_pos"][900] = [np.inf, np.nan, np.nan]
    m = compute(rec)
    assert not m.upright and m.fell_at == pytest.approx(9.0)
    assert math.isnan(m.forward_speed_mps) and math.isnan(m.cot)
    assert math.isnan(m.lateral_drift_m) and math.isnan(m.height_std_m)
    rec = make_rec()
    rec["torso_quat"][800] = np.nan
    m = compute(rec)
    assert not m.upright and "torso_quat" in m.fall_reason
    assert math.isnan(m.heading_change_deg) and math.isnan(m.roll_rms_deg)
    rec = make_rec()
    rec["foot_contact"] = rec["foot_contact"].astype(float)
    rec["foot_contact"][300, 0] = np.nan
    m = compute(rec)
    assert not m.upright and math.isnan(m.duty_factor[0]) and math.isnan(m.duty_factor_mean)


def test_earliest_cause_wins():
    rec = make_rec()
    rec["torso_up"][rec["t"] >= 7.0 - 1e-9] = 0.0
    rec["power"][500] = np.nan
    rec["failure"], rec["failure_time"] = "warning", 8.0
    m = compute(rec)
    assert m.fell_at == pytest.approx(5.0) and "power" in m.fall_reason


# ---------------------------------------------------------------------------- gait


def test_hip_phase_lags_and_period():
    m = compute(make_rec(lags=(0.0, 0.5, 0.75, 0.25), freq=2.0))
    assert np.allclose(m.phase_lags, [0.0, 0.5, 0.75, 0.25], atol=1e-3)
    assert m.phase_error_cycles == pytest.approx(0.0, abs=1e-3)
    assert m.gait_period_s == pytest.approx(0.5, rel=1e-4)
    assert m.gait_cycles >= 18


def test_phase_error_is_circular_and_max_over_legs():
    # RH at 0.35 instead of 0.25; LH at 0.05 instead of 0.75 (error 0.3, wraps)
    m = compute(make_rec(lags=(0.0, 0.5, 0.05, 0.35)))
    assert m.phase_errors[3] == pytest.approx(0.1, abs=1e-3)
    assert m.phase_errors[2] == pytest.approx(0.3, abs=1e-3)
    assert m.phase_error_cycles == pytest.approx(0.3, abs=1e-3)


def test_intended_lags_from_transition_matrix_and_shape_check():
    trot = NAMED_MODES["trot"]  # (0, 0.5, 0.5, 0)
    m = compute(make_rec(lags=(0.0, 0.5, 0.5, 0.0)), intended_lags=trot)
    assert m.phase_error_cycles == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ParameterError, match="intended_lags"):
        compute(make_rec(), intended_lags=[0.0, 0.5])


def test_duty_factor():
    m = compute(make_rec())
    # LF: 35 of every 50 samples; RF: 25 of 50; LH always; RH never
    assert m.duty_factor == pytest.approx((0.7, 0.5, 1.0, 0.0))
    assert m.duty_factor_mean == pytest.approx(0.55)


def test_footfall_intervals():
    n, dt = 20, 0.1
    t = np.arange(n) * dt
    c = np.zeros((n, 4), bool)
    c[3:8, 0] = True  # starts before the window (settle 0.5 s = sample 5)
    c[12:15, 0] = True
    c[:, 2] = True
    c[19, 3] = True
    rec = make_rec()
    rec = {k: (v[:n] if isinstance(v, np.ndarray) else v) for k, v in rec.items()}
    rec["t"], rec["foot_contact"] = t, c
    ff = P.footfall(rec, settle=0.5)
    assert list(ff) == ["LF", "RF", "LH", "RH"]
    expected = {"LF": [(0.5, 0.8), (1.2, 1.5)], "RF": [], "LH": [(0.5, 2.0)], "RH": [(1.9, 2.0)]}
    for leg, want in expected.items():
        assert len(ff[leg]) == len(want)
        assert np.allclose(np.reshape(ff[leg], (-1, 2)), np.reshape(want, (-1, 2)))
    # the intervals add up to the duty factor times the window (15 samples of 0.1 s)
    duty = P.duty_factor(M.as_recording(rec).foot_contact[5:])
    for j, leg in enumerate(ff):
        assert sum(b - a for a, b in ff[leg]) == pytest.approx(duty[j] * 15 * dt)


# ---------------------------------------------------------------------------- inputs, output


def test_settle_too_long_and_bad_arguments():
    with pytest.raises(ParameterError, match="settle"):
        compute(make_rec(), settle=20.0)
    with pytest.raises(ParameterError, match="settle"):
        compute(make_rec(), settle=-1.0)
    with pytest.raises(ParameterError, match="hip_height"):
        M.compute_metrics(make_rec(), intended_lags=WALK_LAGS, standing_height=STAND, hip_height=0)


def test_recording_validation_names_the_field():
    rec = make_rec()
    del rec["power"]
    with pytest.raises(ParameterError, match="'power'"):
        compute(rec)
    rec = make_rec()
    rec["hip_angle"] = rec["hip_angle"][:, :3]
    with pytest.raises(ParameterError, match="'hip_angle'"):
        compute(rec)
    rec = make_rec()
    rec["mass"] = -1.0
    with pytest.raises(ParameterError, match="'mass'"):
        compute(rec)
    rec = make_rec()
    rec["t"] = rec["t"][::-1].copy()
    with pytest.raises(ParameterError, match="'t'"):
        compute(rec)


def test_settle_changes_window():
    rec = make_rec()
    rec["power"] = np.where(rec["t"] < 6.0, 100.0, 50.0)
    m = compute(rec, settle=6.0)
    assert m.settle_s == 6.0 and m.duration_s == pytest.approx(5.99)
    assert m.mean_power_w == pytest.approx(50.0)


def test_to_dict_is_strict_json_and_round_trips(tmp_path):
    m = compute(make_rec(speed=0.0))  # inf COT
    d = m.to_dict()
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)["cot"] == "inf"
    assert M.Metrics.from_dict(json.loads(text)).to_dict() == d
    path = tmp_path / "rec.npz"
    np.savez(path, **make_rec())
    assert M.compute_metrics(
        path, intended_lags=WALK_LAGS, standing_height=STAND, hip_height=HIP
    ).to_dict() == compute(make_rec()).to_dict()


def test_legs_that_do_not_oscillate_give_nan_gait_but_no_fall():
    rec = make_rec()
    rec["hip_angle"][:, 1] = 0.1  # RF held still
    m = compute(rec)
    assert m.upright
    assert math.isnan(m.phase_lags[1]) and math.isnan(m.phase_error_cycles)
    assert m.phase_errors[2] == pytest.approx(0.0, abs=1e-3)


def test_one_speed_definition_path_and_moving_speed_follow_the_heading():
    from cpg_mj.metrics.physics import along_heading, moving_speed, path_length

    dt, n = 0.01, 401
    t = np.arange(n) * dt
    # 0.5 m/s along +x while swaying 2 cm sideways at 2 Hz, facing +x throughout
    pos = np.stack([0.5 * t, 0.02 * np.sin(2 * np.pi * 2 * t), np.zeros(n)], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    assert path_length(pos, quat, dt) == pytest.approx(0.5 * t[-1], rel=1e-12)  # the sway is not distance
    v = moving_speed(pos, quat, dt)
    assert np.nanmax(np.abs(v - 0.5)) < 1e-9 and np.isnan(v[0])
    # facing +y while moving along +x: no progress along the heading
    yaw90 = np.tile([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)], (n, 1))
    assert abs(float(along_heading(pos, yaw90, np.array([0]), np.array([n - 1]))[0])) < 0.03
