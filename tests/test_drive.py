"""Automatic selection on a course (cpg_mj.studies.drive): controllers, closed loop, the CLI."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import cpg_mj
from cpg_mj import cli
from cpg_mj.network.modes import parse_mode
from cpg_mj.network.schedule import Schedule
from cpg_mj.robots.legs import LegMapping
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation
from cpg_mj.studies.controllers import Selector, SpeedLoop, situation
from cpg_mj.studies.course import command_course
from cpg_mj.studies.drive import DriveError, parse_command
from cpg_mj.studies.drive_data import DriveData, ModeCurve, read_drive_data, shipped_path
from cpg_mj.studies.routes import safe_route
from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError

GAIT = {"frequency_hz": 2.0, "hip_amplitude": 0.2, "knee_lift": 0.4, "duty_factor": 0.7, "shape": "warped"}


def _curve(mode, speeds, cots, eligible=None):
    n = len(speeds)
    return ModeCurve(mode, np.array(speeds, float), np.array(eligible if eligible else [True] * n),
                     np.array(cots, float), 0.01 * np.array(cots, float), tuple(dict(GAIT) for _ in range(n)))


def _switching(curves, cost):
    """Toy data over ``curves`` whose safe switches are the keys of ``cost`` (J each)."""
    sw = {(a, b): {"safe": (a, b) in cost, "excess_j": cost.get((a, b), 1.0)} for a in curves for b in curves if a != b}
    return DriveData("toy", 10.0, curves, sw, {})


def _toy(safe=()):
    # walk is cheap and slow, trot reaches everything, gallop is cheap when fast
    curves = {"walk": _curve("walk", [0.1, 0.3], [1.0, 0.8]), "trot": _curve("trot", [0.1, 0.9], [1.2, 0.9]),
              "gallop": _curve("gallop", [0.5, 0.9], [0.9, 0.5])}
    return _switching(curves, dict.fromkeys(safe, 1.0))


def test_parse_command_and_its_errors():
    c = parse_command("0:0.1,15:0.3,30:0.5")
    assert c.times == (0.0, 15.0, 30.0) and c.speeds == (0.1, 0.3, 0.5)
    for bad in ("0:0.1,15:0.3,10:0.5", "0:0.1,0:0.2", "0:-0.1", "0:nan", "0:inf", "inf:0.1", "3:0.1", "", "0:0.1,",
                "a:b", "0:1e300"):
        with pytest.raises(DriveError):
            parse_command(bad)


def test_curves_interpolate_log_cot_in_speed_and_reach_only_between_eligible_speeds():
    c = _curve("m", [0.2, 0.4, 0.6], [1.0, 0.5, 0.25], eligible=[True, True, False])
    assert c.cot_at(0.3)[0] == pytest.approx(np.sqrt(0.5))  # geometric mean: linear on log CoT
    assert c.reaches(0.4) and not c.reaches(0.5) and c.cot_at(0.5) is None and not c.reaches(0.1)
    mapping, f = c.gait_at(0.1)  # below the range: the slowest gait, its frequency scaled down
    assert isinstance(mapping, LegMapping) and f == pytest.approx(1.0)


def test_speed_loop_raises_the_frequency_when_slow_and_stops_integrating_when_held():
    loop = SpeedLoop(kp=0.5, ki=0.5, ceiling_hz=3.0, max_rate_hz_s=100.0, f=2.0)
    assert loop.update(2.0, 0.4, 0.2, 0.1) > 2.0
    loop = SpeedLoop(kp=0.5, ki=0.5, ceiling_hz=2.1, max_rate_hz_s=100.0)
    for _ in range(100):
        f = loop.update(2.0, 0.4, 0.0, 0.1)
    assert f == 2.1 and loop.integral < 1.0  # held at the ceiling, no wind-up
    fast = SpeedLoop(kp=0.5, ki=0.5, ceiling_hz=5.0, max_rate_hz_s=100.0)
    for _ in range(100):  # measured far above the command (a crest): held at half the feed-forward
        f = fast.update(1.4, 0.15, 0.3, 0.1)
    assert f == pytest.approx(0.7) and fast.integral > -1.0
    slow = SpeedLoop(kp=0.5, ki=0.5, ceiling_hz=5.0, max_rate_hz_s=1.0, f=2.0)
    assert slow.update(4.0, 0.4, 0.4, 0.1) == pytest.approx(2.1)  # rate limited


def test_the_selector_takes_any_safe_route_and_never_stays_where_it_cannot_reach():
    data = _toy(safe={("walk", "trot"), ("trot", "gallop")})
    course = command_course((0.0, 5.0), (0.2, 0.8), 20.0)
    sel = Selector(data, course, ["walk", "trot", "gallop"], dwell_s=3.0, hop_s=1.0)
    assert safe_route(data.safe, sel.among, "walk", "gallop") == ["walk", "trot", "gallop"]
    s = situation(course, 6.0, 2.0)
    assert s.speed == 0.8 and not data.curves["walk"].reaches(0.8)
    assert sel.decide(s, "walk", 5.5) == "walk"  # a hop waits hop_s
    assert sel.decide(s, "walk", 4.0) == "trot"  # first hop of walk -> trot -> gallop
    # trot reaches 0.8, gallop is cheaper by far more than a switch: go on to gallop
    assert sel.decide(situation(course, 9.5, 3.0), "trot", 6.0) == "gallop"
    # no safe route at all: stay (and the time is counted as unreached)
    lone = Selector(_toy(), course, ["walk", "trot", "gallop"])
    assert lone.decide(s, "walk", 0.0) == "walk"


def test_a_switch_for_energy_must_pay_its_cost_and_interval():
    data = _toy(safe={("trot", "walk")})
    course = command_course((0.0,), (0.2,), 20.0)
    sel = Selector(data, course, ["walk", "trot", "gallop"], dwell_s=0.0)
    assert sel.decide(situation(course, 1.0, 0.1), "trot", 0.0) == "walk"  # 3.8 m left: pays
    costly = dict(data.switches)
    costly[("trot", "walk")] = {"safe": True, "excess_j": 1e4}
    sel = Selector(DriveData("toy", 10.0, data.curves, costly, {}), course, ["walk", "trot", "gallop"], dwell_s=0.0)
    assert sel.decide(situation(course, 1.0, 0.1), "trot", 0.0) == "trot"


def test_on_the_speed_step_the_selector_is_never_unreached_while_a_safe_reaching_mode_exists():
    data = read_drive_data(shipped_path("quadruped"))
    course = command_course((0.0, 20.0), (0.15, 0.7), 35.0)
    among = list(data.modes)
    sel = Selector(data, course, among, dwell_s=3.0, hop_s=1.0)
    cur, last = sel.first(situation(course, 0.0, 0.0)), 0.0
    for t in np.arange(0.0, 35.0, 0.1):
        s = situation(course, float(t), 0.0)
        m = sel.decide(s, cur, last)
        if m != cur:
            cur, last = m, float(t)
        if not data.curves[cur].reaches(s.speed):
            assert t - last < 1.0 + 1e-9 or not any(
                data.curves[g].reaches(s.speed) and safe_route(data.safe, among, cur, g) for g in among), (t, cur)


def test_the_plan_avoids_a_dead_end_mode():
    # trot is cheapest now, but from trot there is no way to the only mode that reaches
    # the next segment's speed; walk costs a little more now and can go on to gallop
    curves = {"walk": _curve("walk", [0.1, 0.3], [1.0, 0.8]), "trot": _curve("trot", [0.1, 0.3], [0.9, 0.7]),
              "gallop": _curve("gallop", [0.5, 0.9], [0.9, 0.5])}
    sw = {(a, b): {"safe": (a, b) in {("walk", "gallop")}, "excess_j": 1.0} for a in curves for b in curves if a != b}
    data = DriveData("toy", 10.0, curves, sw, {})
    course = command_course((0.0, 10.0), (0.2, 0.8), 20.0)
    among = ["walk", "trot", "gallop"]
    assert Selector(data, command_course((0.0,), (0.2,), 20.0), among).first(situation(course, 0.0, 0.0)) == "trot"
    sel = Selector(data, course, among)
    assert sel.first(situation(course, 0.0, 0.0)) == "walk"
    assert sel.decide(situation(course, 10.5, 2.0), "walk", 0.0) == "gallop"


def test_a_route_under_way_goes_on_to_its_next_hop_without_waiting_a_dwell():
    data = _toy(safe={("walk", "trot"), ("trot", "gallop")})
    course = command_course((0.0, 5.0), (0.2, 0.8), 20.0)
    sel = Selector(data, course, ["walk", "trot", "gallop"], dwell_s=3.0, hop_s=1.0)
    memo = {}
    assert sel.decide(situation(course, 6.0, 2.0), "walk", 0.0, memo) == "trot"
    assert memo["route"] == ["trot", "gallop"]
    assert sel.decide(situation(course, 6.5, 2.1), "trot", 6.0, memo) == "trot"  # a hop waits hop_s
    assert sel.decide(situation(course, 7.1, 2.3), "trot", 6.0, memo) == "gallop"  # not the 3 s dwell


def test_a_mode_entered_pays_its_dwell_so_no_detour_through_a_mode_cheap_only_as_a_way():
    # near the end of a segment: A -> C costs 50 J, A -> B is free and B -> C costs 10 J,
    # but B is dear on the next segment, where a switch to it must be held for the dwell
    from cpg_mj.studies.course import Course, Segment
    curves = {"A": _curve("A", [0.15, 0.4], [2.0, 2.5]), "B": _curve("B", [0.15, 0.4], [3.0, 3.0]),
              "C": _curve("C", [0.15, 0.4], [1.0, 2.0])}
    data = _switching(curves, {("A", "B"): 0.0, ("A", "C"): 50.0, ("B", "C"): 10.0})
    course = Course("top", (Segment(0.4, length_m=3.0), Segment(0.15, length_m=3.0)))
    s = situation(course, 20.0, 2.98)
    assert s.segment == 0 and s.remaining_m == pytest.approx(0.02)
    assert Selector(data, course, list(curves), dwell_s=0.0).decide(s, "A", 0.0) == "B"  # B may be left at once
    held = Selector(data, course, list(curves), dwell_s=3.0)
    assert held.decide(s, "A", 0.0) != "B"
    # entering B pays 3 s in it: 0.02 m here, then 0.4425 m of the next segment, then on to C
    e = lambda c: c * 10.0 * 9.81  # noqa: E731  (J/m of a CoT on the toy's 10 kg)
    want = 0.02 * e(3.0) + 0.4425 * e(3.0) + 10.0 + (3.0 - 0.4425) * e(1.0)
    assert held.entered("B", 0, 0.02, held.plan(0, 0.02)) == pytest.approx(want, rel=1e-3)


def test_no_switch_for_energy_while_the_hind_feet_are_still_on_the_last_segments_ground():
    from cpg_mj.studies.course import Course, Segment
    data = _toy(safe={("trot", "walk")})
    course = Course("two", (Segment(0.2, length_m=3.0), Segment(0.25, length_m=3.0)))
    sel = Selector(data, course, ["walk", "trot", "gallop"], dwell_s=0.0)
    on_both = situation(course, 20.0, 3.1)
    assert on_both.straddling and sel.decide(on_both, "trot", 0.0) == "trot"
    assert not situation(course, 21.0, 3.4).straddling
    assert sel.decide(situation(course, 21.0, 3.4), "trot", 0.0) == "walk"


def test_measured_terrain_sets_safety_and_the_energy_ratio():
    from cpg_mj.studies.course import Segment
    data = dataclasses.replace(_toy(), terrain={"walk": {
        "slope_up": [[4.0, True, 1.5], [8.0, True, 2.0], [12.0, False, float("nan")], [16.0, True, 3.0]],
        "friction": [[0.6, True, 1.1], [0.4, False, float("nan")], [0.25, True, 1.3]]}})
    up = lambda d: Segment(0.2, length_m=1.0, slope_deg=d)  # noqa: E731
    assert data.safe_on("walk", up(8.0)) and not data.safe_on("walk", up(9.0))
    assert not data.safe_on("walk", up(16.0))  # a pass beyond a failure does not count
    assert data.ground_ratio("walk", up(6.0)) == pytest.approx(1.75)
    assert data.ground_ratio("walk", up(2.0)) == pytest.approx(1.25)  # 1 on flat ground
    assert data.energy_per_m("walk", 0.2, up(4.0))[0] == pytest.approx(1.5 * data.energy_per_m("walk", 0.2)[0])
    slick = lambda mu: Segment(0.2, length_m=1.0, friction=mu)  # noqa: E731
    assert data.safe_on("walk", slick(0.6), floor_mu=1.0) and not data.safe_on("walk", slick(0.5), floor_mu=1.0)
    assert data.safe_on("walk", slick(1.2), floor_mu=1.0)  # above the floor's friction
    assert data.ground_ratio("walk", slick(0.8)) == pytest.approx(1.05)
    cheap = dataclasses.replace(data, terrain={"walk": {"friction": [[0.5, True, 0.7]]}})
    assert cheap.ground_ratio("walk", slick(0.5)) == 1.0  # no saving counted on slippery ground
    assert not data.safe_on("trot", up(4.0))  # no measured ground and no limits: flat only
    back = DriveData.from_dict(json.loads(json.dumps(io.json_safe(data.to_dict()))), "x")
    assert back.terrain["walk"]["slope_up"][1] == [8.0, True, 2.0]
    # measured at two speeds: the ratio is interpolated in speed, a level counts only when
    # passed at both
    two = dataclasses.replace(_toy(), terrain={"walk": {"slope_up": [
        [8.0, True, 2.0, 0.2], [12.0, True, 3.0, 0.2], [8.0, True, 4.0, 0.4], [12.0, False, float("nan"), 0.4]]}})
    at = lambda v, d: Segment(v, length_m=1.0, slope_deg=d)  # noqa: E731
    assert two.ground_ratio("walk", at(0.3, 8.0)) == pytest.approx(3.0)
    assert two.ground_ratio("walk", at(0.1, 8.0)) == pytest.approx(2.0)  # held below the slowest
    assert two.safe_on("walk", at(0.2, 8.0)) and not two.safe_on("walk", at(0.2, 10.0))


def test_closed_loop_runs_set_the_level_of_a_curve_and_the_study_feeds_them():
    from cpg_mj.studies.drive_data import closed_loop_from_study
    base = _toy()
    flat = base.energy_per_m("trot", 0.5)[0]
    at_01, at_09 = base.energy_per_m("trot", 0.1)[0], base.energy_per_m("trot", 0.9)[0]
    data = dataclasses.replace(base, closed_loop={"trot": [[0.1, 1.5 * at_01], [0.9, 0.5 * at_09]]})
    assert data.energy_per_m("trot", 0.1)[0] == pytest.approx(1.5 * at_01)
    assert data.energy_per_m("trot", 0.5)[0] == pytest.approx(1.0 * flat)  # halfway between the factors
    assert data.energy_per_m("walk", 0.2) == base.energy_per_m("walk", 0.2)  # not measured: unchanged
    doc = {"ground": [{"speed_mps": 0.4, "modes": {"trot": {"flat_passed": True, "flat_j_per_m": [10.0, 12.0]},
                                                   "walk": {"flat_passed": False, "flat_j_per_m": [9.0]}}}],
           "switches": {"speeds": [{"speed_mps": 0.4, "alone": {"trot": {"upright": True, "steady": True,
                                                                         "j_per_m": 14.0}}}]}}
    assert closed_loop_from_study(doc) == {"trot": [[0.4, 12.5]]}  # mean of 11 and 14; a fall is left out


def test_the_switch_study_reads_a_switch_as_safe_only_when_every_speed_says_so():
    from cpg_mj.studies.course_study import combine_switches
    per = [{"pairs": [{"from": "a", "to": "b", "safe": True, "excess_j": 10.0},
                      {"from": "b", "to": "a", "safe": True, "excess_j": 4.0}]},
           {"pairs": [{"from": "a", "to": "b", "safe": False, "excess_j": 30.0}]}]
    got = {(p["from"], p["to"]): p for p in combine_switches(per)}
    assert not got[("a", "b")]["safe"] and got[("a", "b")]["excess_j"] == 20.0 and got[("a", "b")]["speeds"] == 2
    assert got[("b", "a")]["safe"]


def test_steering_a_simulation_equals_the_same_plan_made_in_advance():
    cfg = SimConfig(seconds=2.0)
    walk, trot = parse_mode("walk"), parse_mode("trot")
    m2 = LegMapping(hip_amplitude=0.3, knee_lift=0.3, duty_factor=0.6)
    planned = Simulation(cfg, [Schedule(((0, walk), (100, trot)))], [0],
                         frequencies=[[(0, 2.0), (100, 2.5)]], max_frequency_hz=5.0, mappings=[m2]).run()
    live = Simulation(cfg, [Schedule.constant(walk)], [0], frequencies=[[(0, 2.0)]], max_frequency_hz=5.0,
                      mappings=[m2]).run(until=100)
    live.steer(0, mode=trot, mode_index=1, frequency_hz=2.5)
    live.run()
    a, b = planned.recordings()[0], live.recordings()[0]
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.cpg_x, b.cpg_x)
    with pytest.raises(ParameterError):
        Simulation(cfg, [walk], [0]).steer(0, frequency_hz=2.0)
    with pytest.raises(ParameterError):
        Simulation(cfg, [walk], [0], frequencies=[[(0, 2.0)]]).steer(0, frequency_hz=4.0)  # above its RK4 steps


def test_a_turn_yaws_the_robot_its_way_and_no_turn_changes_nothing():
    from cpg_mj.metrics.physics import headings
    from cpg_mj.studies.controllers import heading_turn
    cfg = SimConfig(seconds=4.0)
    trot = parse_mode("trot")
    yaw = {}
    for u in (None, 0.0, 0.3, -0.3):
        s = Simulation(cfg, [trot], [0], frequencies=[[(0, 2.0)]]).run(until=100)
        if u is not None:
            s.steer(0, turn=u)
        r = s.run().recordings()[0]
        yaw[u] = r
    assert np.array_equal(yaw[None].qpos, yaw[0.0].qpos)  # a zero turn leaves the run bit for bit
    turned = {u: float(headings(yaw[u].torso_quat)[-1] - headings(yaw[u].torso_quat)[100]) for u in (0.0, 0.3, -0.3)}
    assert turned[0.3] > turned[0.0] + 0.2 and turned[-0.3] < turned[0.0] - 0.2  # left, right (> 11 deg)
    with pytest.raises(ParameterError):
        Simulation(cfg, [trot], [0]).steer(0, turn=0.9)
    # the heading loop turns toward the centre line and along it
    assert heading_turn(0.0, 1.0) < 0 < heading_turn(0.0, -1.0) and heading_turn(0.2, 0.0) < 0


def test_steering_the_mapping_changes_the_motion():
    cfg = SimConfig(seconds=1.5)
    walk = parse_mode("walk")
    runs = []
    for hip in (0.25, 0.4):
        s = Simulation(cfg, [walk], [0], frequencies=[[(0, 2.0)]], mappings=[LegMapping()]).run(until=50)
        s.steer(0, mapping=LegMapping(hip_amplitude=hip))
        runs.append(s.run().recordings()[0])
    assert np.array_equal(runs[0].qpos[:50], runs[1].qpos[:50]) and not np.array_equal(runs[0].qpos, runs[1].qpos)


DRIVE = ["drive", "--command", "0:0.2,3:0.4", "--seconds", "7", "--seeds", "1", "--modes", "walk,trot,gallop",
         "--no-video", "--quiet"]


def test_cli_drive_writes_its_folder_and_the_api_gives_the_same_numbers(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*DRIVE, "--out", str(out)]) == 0
    doc = json.loads((out / "drive.json").read_text())
    assert doc["status"] == "complete"
    names = {r["controller"] for r in doc["controllers"]}
    assert names == {"selector", "fixed walk", "fixed trot", "fixed gallop", "threshold walk/trot/gallop"}
    for r in doc["controllers"]:
        for k in ("falls", "energy_per_m_j", "tracking_rms_mps", "unreached_s", "switches"):
            assert k in r, k
    for f in ("controllers.csv", "course.png", "course.json", "decisions.npz", "recordings/selector_seed0.npz"):
        assert (out / f).stat().st_size > 0, f
    sel = next(r for r in doc["controllers"] if r["controller"] == "selector")
    assert sel["falls"] == 0 and sel["completed"] == 1 and 0 < sel["energy_per_m_j"] < 1e4
    assert sel["tracking_rms_mps"] < 0.1  # the speed loop tracks the command
    res = cpg_mj.drive(cpg_mj.DriveConfig(command="0:0.2,3:0.4", seconds=7.0, seeds=1,
                                          modes=("walk", "trot", "gallop")))
    assert [r["work_j"] for r in doc["runs"]] == [r["work_j"] for r in res["metrics"]]  # bit for bit
    from cpg_mj.studies.drive import SETTLE_S
    for row, rec in zip(res["metrics"], res["recordings"]):  # the torso's distance from the centre line
        t = np.asarray(rec.t)
        on = (t >= SETTLE_S) & (t <= (row["finish_s"] if row["finish_s"] is not None else t[-1]))
        side = np.asarray(rec.torso_pos)[on, 1] - res["ground"].y0
        assert row["off_line_rms_m"] == pytest.approx(float(np.sqrt(np.mean(side ** 2))), rel=1e-12)
        assert row["off_line_max_m"] == pytest.approx(float(np.abs(side).max()), rel=1e-12)
        assert 0.0 < row["off_line_rms_m"] <= row["off_line_max_m"] < 1.0
    agg = {r["controller"]: r for r in doc["controllers"]}
    assert agg["selector"]["off_line_max_m"] == max(r["off_line_max_m"] for r in doc["runs"] if r["controller"] == "selector")
    for r in doc["runs"]:  # each segment's share: together the whole run, but for the samples between segments
        parts = r["segments"]
        assert len(parts) == 2 and all(p["path_m"] > 0.1 for p in parts)
        assert sum(p["work_j"] for p in parts) == pytest.approx(r["work_j"], rel=0.02)
        assert sum(p["path_m"] for p in parts) == pytest.approx(r["path_m"], rel=0.02)
    assert "switching for free, costs" in capsys.readouterr().out


def test_the_oracle_takes_the_cheapest_completing_fixed_mode_on_each_segment():
    from cpg_mj.studies.drive import oracle

    def row(name, cells, verdict="tie"):
        return {"controller": name, "verdict": verdict, "segment_energy_per_m_j": cells}

    agg = [row("selector", [[1.0, 1.0], [1.0, 1.0]], None),
           row("fixed a", [[100.0, 1.0], [200.0, 3.0]]),  # 175 J/m over the course: the best fixed mode
           row("fixed b", [[50.0, 1.0], [300.0, 3.0]]),  # 237.5
           row("fixed c", [[10.0, 1.0], [10.0, 3.0]], "did not complete")]
    o = oracle(agg)
    assert o["per_segment"] == ["fixed b", "fixed a"] and o["best_fixed"] == "fixed a"
    assert o["energy_per_m_j"] == pytest.approx((50.0 + 600.0) / 4.0)
    assert o["best_fixed_energy_per_m_j"] == pytest.approx(175.0)
    assert oracle([row("fixed c", [[10.0, 1.0]], "did not complete")]) is None


@pytest.mark.parametrize("text,match", [
    ('[[segment]]\nduration_s = 5.0\nspeed_mps = 0.3\ncolour = "red"\n', "unknown key 'colour'"),
    ("[[segment]]\nduration_s = -5.0\nspeed_mps = 0.3\n", "duration_s must be in"),
    ("[[segment]]\nlength_m = 3.0\nspeed_mps = 0.3\nslope_deg = 80.0\n", "slope_deg must be in"),
    ("[[segment]]\nlength_m = 3.0\nduration_s = 3.0\nspeed_mps = 0.3\n", "exactly one of"),
    ("[[segment]]\nlength_m = 3.0\nspeed_mps = 0.3\n[[segment.push]]\nat_s = 1.0\ndirection = \"up\"\ndv_mps = 1\n",
     "direction must be"),
    ("[[segment]]\nlength_m = 3.0\nspeed_mps = 2.5\n", "cannot be traversed: no mode reaches 2.5"),
    ("[[segment]]\nlength_m = 3.0\nspeed_mps = 0.4\nslope_deg = 24.0\n", "cannot be traversed"),
    ("[[segment\n", "not valid TOML"),
])
def test_bad_course_files_one_line_exit_2_before_any_simulation(tmp_path, capsys, text, match, monkeypatch):
    course = tmp_path / "c.toml"
    course.write_text(text)
    from cpg_mj.studies import drive

    def no_physics(*a, **k):
        raise AssertionError("simulated a bad course")
    monkeypatch.setattr(drive, "run_course", no_physics)
    rc = cli.main(["drive", "--course", str(course), "--out", str(tmp_path / "run"), "--no-video"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("cpg-mj: error:") and err.count("\n") == 1, err
    assert match in err and not (tmp_path / "run").exists()


def test_drive_without_data_for_the_robot_says_how_to_make_it(tmp_path, capsys):
    from tests.test_reliability3 import quad_description

    desc = quad_description(tmp_path, "nodata")
    rc = cli.main(["drive", "--robot", str(desc), "--out", str(tmp_path / "run"), "--no-video"])
    err = capsys.readouterr().err
    assert rc == 2 and "no drive data for robot" in err and "experiments/drive_data.py" in err


def test_the_ground_study_reads_work_and_distance_over_the_feature_stretch_only():
    from types import SimpleNamespace

    from cpg_mj.studies.course_study import ground_course, stretch_energy
    t = np.arange(0.0, 20.0, 0.01)
    x = 0.5 + 0.4 * t  # 0.4 m/s from 0.5 m past x0 = 0.5
    pos = np.stack([x, np.zeros_like(x), np.full_like(x, 0.3)], 1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    power = np.where(t < 5.0, 10.0, 30.0)  # the stretch [1.5, 4.5] m is crossed from 3.75 s to 11.25 s
    rec = SimpleNamespace(t=t, torso_pos=pos, torso_quat=quat, power=power)
    work, d = stretch_energy(rec, 0.5, 1.5, 4.5)
    assert d == pytest.approx(3.0, abs=0.01)
    assert work == pytest.approx(10.0 * 1.25 + 30.0 * 6.25, abs=0.3)
    assert stretch_energy(rec, 0.5, 1.5, 99.0) is None  # never got past the end: no reading
    c = ground_course("slope_down", 8.0)
    assert [s.slope_deg for s in c.segments] == [0.0, -8.0, 0.0] and c.length_m == pytest.approx(6.0)


def _script(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_exp_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("args, match", [
    (["--ground-speeds", "0.4,0.2"], "--ground-speeds must increase"),
    (["--ground-speeds", "fast"], "--ground-speeds must be numbers"),
    (["--levels", "ice=1"], "the kind must be one of"),
    (["--levels", "slope_up=12,40"], "each level must be in [0, 25]"),
    (["--levels", "friction=0.2,x"], "levels must be numbers"),
])
def test_the_drive_study_refuses_bad_speeds_and_levels_before_any_simulation(tmp_path, capsys, monkeypatch, args,
                                                                             match):
    from cpg_mj.studies import course_study

    mod = _script("drive_study")

    def no_physics(*a, **k):
        raise AssertionError("simulated with bad arguments")
    monkeypatch.setattr(course_study, "run_course", no_physics)
    rc = mod.main(args + ["--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and err.count("\n") == 1, err
    assert not (tmp_path / "run").exists()


def test_the_drive_study_measures_only_the_levels_and_speeds_asked(monkeypatch):
    from types import SimpleNamespace

    from cpg_mj.studies import course_study

    mod = _script("drive_study")
    assert mod._levels(None) is None and mod._levels(["slope_up=13,14", "rough=0.01"]) == {
        "slope_up": (13.0, 14.0), "rough": (0.01,)}
    ran = []

    def fake(dc, course, *a, **k):
        seg = course.segments[1]
        ran.append((course.name, seg.speed_mps, seg.slope_deg, seg.rough_m))
        return {"jobs": [], "metrics": [], "recordings": [], "ground": SimpleNamespace(x0=0.0)}
    monkeypatch.setattr(course_study, "run_course", fake)
    doc = course_study.ground_study(None, None, ["trot"], levels=mod._levels(["slope_up=13,14", "rough=0.01"]),
                                    speed=0.3)
    assert ran == [("flat", 0.3, 0.0, 0.0), ("slope_up 13", 0.3, 13.0, 0.0), ("slope_up 14", 0.3, 14.0, 0.0),
                   ("rough 0.01", 0.3, 0.0, 0.01)]
    assert doc["levels"] == {"slope_up": [13.0, 14.0], "rough": [0.01]} and doc["speed_mps"] == 0.3


def test_drive_data_refuses_a_partial_drive_study(tmp_path):
    from pathlib import Path

    mod = _script("drive_data")
    ground = {"speed_mps": 0.3, "seeds": [100], "levels": {"slope_up": [13.0]}, "modes": {}}
    for doc, what in [({"robot": "quadruped", "ground": [ground]}, "no switch study"),
                      ({"robot": "quadruped", "ground": [ground], "switches": {}}, "no slope_down, friction, rough")]:
        study = tmp_path / what.replace(" ", "_").replace(",", "")
        study.mkdir()
        (study / "drive_study.json").write_text(json.dumps(doc))
        matched = Path(__file__).resolve().parents[1] / "docs" / "results" / "matched-quadruped"
        with pytest.raises(SystemExit) as e:
            mod.main(["--robot", "quadruped", "--matched", str(matched), "--study", str(study),
                      "--out", str(tmp_path / "data.json")])
        assert "partial drive study" in str(e.value) and what in str(e.value)
        assert not (tmp_path / "data.json").exists()


def _split_study(doc: dict) -> list[dict]:
    """The stored drive study cut in three: its switches; its slopes at every speed; the
    rest of its ground at every speed (each with the flat ground it measured)."""
    import copy

    sw = {k: doc[k] for k in ("robot", "modes", "command", "switches")}
    parts = [sw]
    for kinds in (("slope_up", "slope_down"), ("friction", "rough")):
        part = {k: doc[k] for k in ("robot", "modes", "command")}
        part["ground"] = []
        for g in doc["ground"]:
            g = copy.deepcopy(g)
            g["levels"] = {k: q for k, q in g["levels"].items() if k in kinds}
            for rows in g["modes"].values():
                for k in [k for k in rows if k not in kinds and k not in ("flat_j_per_m", "flat_passed")]:
                    del rows[k]
            part["ground"].append(g)
        parts.append(part)
    return parts


def test_drive_studies_measured_in_parts_merge_into_the_whole_study():
    from pathlib import Path

    from cpg_mj.studies.drive_data import closed_loop_from_study, merge_studies, terrain_from_study

    path = Path(__file__).resolve().parents[1] / "docs" / "results" / "drive-study" / "drive_study.json"
    whole = json.loads(path.read_text())
    parts = _split_study(whole)
    merged = merge_studies(parts[::-1])
    assert terrain_from_study(merged) == terrain_from_study(whole)
    assert closed_loop_from_study(merged) == closed_loop_from_study(whole)
    assert merged["switches"] == whole["switches"]
    assert [g["levels"] for g in merged["ground"]] == [g["levels"] for g in whole["ground"]]
    # the same cells twice are the same cells
    assert terrain_from_study(merge_studies(parts + parts[1:])) == terrain_from_study(whole)


def test_merging_drive_studies_refuses_disagreeing_cells_a_broken_grid_and_two_switch_studies():
    import copy
    from pathlib import Path

    from cpg_mj.studies.drive_data import DriveDataError, merge_studies

    path = Path(__file__).resolve().parents[1] / "docs" / "results" / "drive-study" / "drive_study.json"
    sw, slopes, rest = _split_study(json.loads(path.read_text()))
    bad = copy.deepcopy(slopes)
    bad["ground"][1]["modes"]["trot"]["slope_up"][2][2] += 1e-12
    with pytest.raises(DriveDataError, match="disagree on trot at slope_up 12, 0.4 m/s"):
        merge_studies([sw, slopes, bad])
    flat = copy.deepcopy(rest)
    flat["ground"][0]["modes"]["walk"]["flat_j_per_m"][0] *= 1.0 + 1e-15
    with pytest.raises(DriveDataError, match="disagree on walk's flat ground at 0.2 m/s"):
        merge_studies([sw, slopes, flat])
    one_speed = copy.deepcopy(rest)
    one_speed["ground"] = one_speed["ground"][:1]
    with pytest.raises(DriveDataError, match="is not measured at 0.4 m/s"):
        merge_studies([sw, slopes, one_speed])
    with pytest.raises(DriveDataError, match="more than one drive study has a switch study"):
        merge_studies([sw, slopes, rest, sw])
    other = dict(rest, modes=["walk", "trot"])
    with pytest.raises(DriveDataError, match="same robot and modes"):
        merge_studies([sw, slopes, other])
    assert merge_studies([sw, slopes, rest])["ground_build"] == "boxes"  # a study that does not say: boxes
    with pytest.raises(DriveDataError, match="different grounds"):
        merge_studies([sw, slopes, dict(rest, ground_build="seamless")])


def test_the_drive_refuses_data_measured_on_another_ground_build(tmp_path):
    from cpg_mj.studies import drive as dr

    with pytest.raises(DriveError, match="measured on the boxes ground, not the seamless one"):
        dr.prepare(dr.drive_config({"robot": "quadruped", "drive.ground_build": "seamless"}))
    dc = dr.drive_config({"robot": "quadruped"})  # no build named: the data's, whichever it is
    data = dr.drive_data(dc)
    for build in ("seamless", "boxes"):
        assert dr.ground_build(dc, dataclasses.replace(data, ground_build=build)) == build
        assert dr.ground_build(dataclasses.replace(dc, ground_build=build), data) == build
    shipped = json.loads(shipped_path("quadruped").read_text())
    assert read_drive_data(shipped_path("quadruped")).ground_build == shipped["ground_build"] == "boxes"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(dict(shipped, ground_build="sand")))
    with pytest.raises(Exception, match="ground_build 'sand' is not one of boxes, seamless"):
        read_drive_data(bad)
    assert cli.main(["drive", "--ground-build", "sand", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_every_drive_switch_blends_as_set_and_data_of_another_blend_is_refused(tmp_path, capsys):
    from cpg_mj.studies import drive as dr

    dc = dr.drive_config({"robot": "quadruped"})
    data = dr.drive_data(dc)
    course = dr.drive_course(dc)
    for blend in (0.0, 0.5, dc.blend_cycles):
        d = dc.replace(**{"drive.blend_cycles": blend})
        assert dr.course_run(d, course, "boxes").sim.switch_blend_cycles == blend
    assert read_drive_data(shipped_path("quadruped")).switch_blend_cycles == data.switch_blend_cycles
    other = dataclasses.replace(data, switch_blend_cycles=dc.blend_cycles + 1.0)
    path = tmp_path / "other.json"
    path.write_text(json.dumps(other.to_dict()))
    assert read_drive_data(path).switch_blend_cycles == other.switch_blend_cycles
    with pytest.raises(DriveError, match="measured its switches blended over"):
        dr.prepare(dc.replace(**{"drive.data": str(path)}))
    dr.prepare(dc.replace(**{"drive.data": str(path), "drive.blend_cycles": other.switch_blend_cycles}))
    capsys.readouterr()
    assert cli.main(["drive", "--data", str(path), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--blend" in err[0] and not (tmp_path / "x").exists()
    assert cli.main(["drive", "--set", "switch_blend_cycles=1", "--out", str(tmp_path / "y")]) == 2
    assert "drive.blend_cycles" in capsys.readouterr().err and not (tmp_path / "y").exists()
    # a transitions run's smoothed style counts only at its own blend; its instant style at 0
    trans = Path(__file__).resolve().parents[1] / "docs" / "results" / "transitions" / "transitions.json"
    blend = json.loads(trans.read_text())["settings"]["blend_cycles"]
    with pytest.raises(DriveError, match=f"blends its smoothed switches over {blend:g} gait cycles"):
        dr.drive_data(dc.replace(**{"drive.transitions": str(trans), "drive.blend_cycles": blend + 1.0}))
    smooth = dr.drive_data(dc.replace(**{"drive.transitions": str(trans), "drive.blend_cycles": blend})).safe
    instant = dr.drive_data(dc.replace(**{"drive.transitions": str(trans), "drive.blend_cycles": 0.0})).safe
    assert smooth and instant and smooth != instant


def test_a_pushed_segment_without_push_limits_says_which_runs_are_missing(tmp_path):
    from cpg_mj.studies.course import read_course
    from cpg_mj.studies.drive_data import DriveDataError, check_course

    data = read_drive_data(shipped_path("quadruped"))
    f = tmp_path / "pushed.toml"
    f.write_text('[[segment]]\nlength_m = 3.0\nspeed_mps = 0.3\nfriction = 0.5\n'
                 '[[segment.push]]\nat_s = 1.0\ndirection = "+y"\ndv_mps = 0.3\n')
    course = read_course(f)
    modes = list(data.curves)
    check_course(data, course, modes, floor_mu=1.0)  # the push limits are measured: it is safe
    without = dataclasses.replace(data, ground={})
    with pytest.raises(DriveDataError, match=r"not safe on mu 0.5 with 1 push \(no push limits measured for "
                                             r"quadruped: `cpg-mj evaluate --scenario all`"):
        check_course(without, course, modes, floor_mu=1.0)


def test_a_mode_entered_at_a_segments_very_end_is_forced_out_by_the_next_segments_plan():
    # B is entered with 0 m of the first segment left and cannot reach the second's speed:
    # it leaves at once by the one safe chain there, B -> C (50 J), and C goes on. The
    # first segment's plan would have let it leave through A (B -> A -> C, 10 J): a chain
    # the route does not take, from a segment the robot is no longer on.
    from cpg_mj.studies.course import Course, Segment
    curves = {"A": _curve("A", [0.15, 0.4], [2.0, 2.5]), "B": _curve("B", [0.15, 0.3], [3.0, 3.0]),
              "C": _curve("C", [0.15, 0.4], [1.0, 2.0])}
    data = _switching(curves, {("B", "A"): 0.0, ("A", "C"): 10.0, ("B", "C"): 50.0})
    course = Course("edge", (Segment(0.2, length_m=3.0), Segment(0.4, length_m=3.0)))
    sel = Selector(data, course, list(curves), dwell_s=3.0)
    after = sel.plan(1, 3.0)
    assert math.isinf(after["B"])
    got = sel.entered("B", 0, 0.0, sel.plan(0, 0.0))
    assert got == pytest.approx(50.0 + after["C"])
    assert got > 10.0 + after["C"]


def test_a_tie_says_how_many_seeds_would_separate_it():
    """Each comparison with the selector carries the seeds a paired interval needs at its
    spread: more than it has for a tie, and the summary's sentence says so."""
    from cpg_mj.metrics.confidence import seeds_to_separate
    from cpg_mj.studies import drive as dr
    from cpg_mj.studies.drive_report import separate_text

    def run(name, seed, e):
        return {"controller": name, "seed": seed, "upright": True, "completed": True, "switches": 0,
                "energy_per_m_j": e, "tracking_rms_mps": 0.0, "unreached_s": 0.0, "off_speed_s": 0.0,
                "off_line_rms_m": 0.0, "off_line_max_m": 0.0, "modes_used": ["trot"]}

    sel = [100.0, 100.0, 100.0]
    rows = ([run("selector", s, e) for s, e in enumerate(sel)]
            + [run("fixed trot", s, e + d) for s, (e, d) in enumerate(zip(sel, [1.0, 2.0, 0.0]))]
            + [run("fixed walk", s, e + d) for s, (e, d) in enumerate(zip(sel, [9.0, 10.0, 11.0]))])
    agg = {r["controller"]: r for r in dr.aggregate_metrics(rows)}
    trot, walk = agg["fixed trot"], agg["fixed walk"]
    assert trot["verdict"] == "tie" and walk["verdict"] == "selector cheaper"
    assert trot["seeds_to_separate"] == seeds_to_separate(1.0, 1.0) == 7.0  # t_5 / sqrt(6) > 1 > t_6 / sqrt(7)
    assert walk["seeds_to_separate"] <= 3
    s = dr.summary(list(agg.values()))
    assert s["best_fixed"] == "fixed trot" and s["best_fixed_seeds_to_separate"] == 7.0
    assert separate_text(s) == " (about 7 seeds would separate them at this spread)"
    assert separate_text({**s, "versus_best_fixed": "selector cheaper"}) == ""
    assert separate_text({**s, "best_fixed_seeds_to_separate": 5000.0}).startswith(" (more than 1000 seeds")
