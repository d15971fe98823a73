"""Automatic selection on a course (cpg_mj.studies.drive): controllers, closed loop, the CLI."""

import json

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
from cpg_mj.util.errors import ParameterError

GAIT = {"frequency_hz": 2.0, "hip_amplitude": 0.2, "knee_lift": 0.4, "duty_factor": 0.7, "shape": "warped"}


def _curve(mode, speeds, cots, eligible=None):
    n = len(speeds)
    return ModeCurve(mode, np.array(speeds, float), np.array(eligible if eligible else [True] * n),
                     np.array(cots, float), 0.01 * np.array(cots, float), tuple(dict(GAIT) for _ in range(n)))


def _toy(safe=()):
    # walk is cheap and slow, trot reaches everything, gallop is cheap when fast
    curves = {"walk": _curve("walk", [0.1, 0.3], [1.0, 0.8]), "trot": _curve("trot", [0.1, 0.9], [1.2, 0.9]),
              "gallop": _curve("gallop", [0.5, 0.9], [0.9, 0.5])}
    pairs = {(a, b): {"safe": (a, b) in safe, "excess_j": 1.0} for a in curves for b in curves if a != b}
    return DriveData("toy", 10.0, curves, pairs, {})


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
