"""Speed-commanded gait selection (cpg_mj.studies.drive) and the frequency schedule in physics."""

import json

import numpy as np
import pytest

from cpg_mj import cli
from cpg_mj.network import phase
from cpg_mj.network.modes import parse_mode
from cpg_mj.network.schedule import Schedule
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation, simulate
from cpg_mj.studies.drive import (
    Command,
    DriveError,
    SpeedTable,
    check_reachable,
    parse_command,
    plan_fixed,
    plan_selector,
    plan_threshold,
)
from cpg_mj.util.errors import ParameterError

TROT = parse_mode("trot")


def _table():
    # three modes, speeds rising with frequency; "b" is better at low speed, "a" at high
    return SpeedTable(
        robot="toy", modes=("walk", "trot", "gallop"), frequencies=(1.0, 2.0, 3.0),
        speed=np.array([[0.1, 0.2, 0.3], [0.15, 0.3, 0.6], [0.05, 0.25, 0.45]]),
        cot=np.ones((3, 3)),
        criterion=np.array([[0.5, 0.6, 0.5], [0.4, 0.55, 0.8], [0.7, 0.5, 0.4]]),
        upright=np.array([[True, True, True], [True, True, True], [True, True, False]]),
    )


def test_parse_command_and_its_errors():
    c = parse_command("0:0.1,15:0.3,30:0.5")
    assert c.times == (0.0, 15.0, 30.0) and c.speeds == (0.1, 0.3, 0.5)
    assert list(c.at([0, 14.99, 15, 100])) == [0.1, 0.1, 0.3, 0.5]
    for bad in ("0:0.1,15:0.3,10:0.5", "0:0.1,0:0.2", "0:-0.1", "0:nan", "0:inf", "inf:0.1", "3:0.1", "", "0:0.1,",
                "a:b", "0:1e300"):
        with pytest.raises(DriveError):
            parse_command(bad)


def test_reach_interpolates_on_the_upright_rising_segment():
    t = _table()
    f, c = t.reach("trot", 0.45)
    assert f == pytest.approx(2.5) and c == pytest.approx(0.675)
    assert t.reach("walk", 0.35) is None  # beyond walk's range
    assert t.reach("gallop", 0.4) is None  # gallop fell at 3 Hz: that segment is not usable
    assert t.best(0.45)[0] == "trot"
    assert t.best(0.1)[0] == "gallop"
    with pytest.raises(DriveError, match="no mode reaches 0.7"):
        check_reachable(Command((0.0, 5.0), (0.2, 0.7)), t)
    assert SpeedTable.from_dict(json.loads(json.dumps(t.to_dict()))).reach("trot", 0.45)[0] == pytest.approx(2.5)


def test_selector_dwells_switches_only_along_safe_pairs_and_sets_frequency():
    t = _table()
    cmd = Command((0.0, 2.0, 2.5), (0.1, 0.45, 0.1))
    dt = 0.01
    safe = {("gallop", "trot"), ("trot", "gallop")}
    p = plan_selector(cmd, t, 600, dt, safe, dwell_s=1.0, hysteresis=0.0)
    assert p.modes[0] == "gallop"
    k_up = p.modes.index("trot")
    assert k_up == 200  # the command rises at 2 s and gallop cannot reach 0.45
    # back at 2.5 s the command drops, but the dwell holds trot until 3 s
    assert set(p.modes[200:300]) == {"trot"} and p.modes[300] == "gallop"
    assert p.switches == 2
    # trot reaches 0.45 at 2.5 Hz: approached at the rate limit (1 Hz/s) from gallop's 1.25 Hz
    assert p.frequency[0] == pytest.approx(1.25) and p.frequency[249] > p.frequency[200]
    assert np.all(np.abs(np.diff(p.frequency)) <= 1.0 * dt + 1e-9)
    # with no safe pair the selector never leaves its first mode, and says when it falls short
    stuck = plan_selector(cmd, t, 600, dt, set(), dwell_s=1.0)
    assert set(stuck.modes) == {"gallop"} and stuck.unreached_s == pytest.approx(0.5)
    assert plan_fixed(cmd, t, "walk", 600, dt).unreached_s == pytest.approx(0.5)
    th = plan_threshold(cmd, t, 600, dt, 0.2, 0.4)
    assert th.modes[0] == "walk" and th.modes[210] == "gallop" and th.switches == 2


def test_frequency_schedule_in_physics():
    cfg = SimConfig(seconds=5.0)
    plain = simulate(cfg, [TROT], [0])[0]
    same, faster = simulate(cfg, [TROT, TROT], [0, 0], frequencies=[[(0, 2.0)], [(0, 2.0), (250, 3.0)]])
    assert np.array_equal(plain.qpos, same.qpos) and np.array_equal(plain.cpg_x, same.cpg_x)
    assert np.array_equal(plain.qpos[:250], faster.qpos[:250])
    late = faster.hip_angle[300:]
    r = phase.measure(late - late.mean(axis=0), 0.01)
    assert r.periods[0] == pytest.approx(1 / 3, rel=0.01)
    for bad in ([[(1, 2.0)]], [[(0, 2.0), (0, 3.0)]], [[(0, 0.0)]], [[(0, 20.0)]], [[(0, 2.0)], [(0, 2.0)]]):
        with pytest.raises(ParameterError):
            simulate(cfg, [TROT], [0], frequencies=bad)


def _drive(tmp_path, *args):
    table = tmp_path / "speed.json"
    table.write_text(json.dumps(_table().to_dict()))
    trans = tmp_path / "transitions.json"
    trans.write_text(json.dumps({"pairs": []}))
    return cli.main(["drive", "--speed-table", str(table), "--transitions", str(trans),
                     "--modes", "walk,trot,gallop", "--out", str(tmp_path / "run"), *args])


@pytest.mark.parametrize("command", ["0:0.1,15:0.3,10:0.5", "0:-0.2", "0:nan", "0:0.1,5:0.9"])
def test_cli_bad_commands_one_line_exit_2_nothing_written(command, tmp_path, capsys):
    rc = _drive(tmp_path, "--command", command)
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("cpg-mj: error:") and err.count("\n") == 1
    assert not (tmp_path / "run").exists()
    if command.endswith("0.9"):
        assert "no mode reaches 0.9" in err


def test_cli_drive_run_writes_its_folder(tmp_path, capsys):
    table = tmp_path / "speed.json"
    table.write_text(json.dumps(_table().to_dict()))
    trans = tmp_path / "transitions.json"
    trans.write_text(json.dumps({"pairs": [{"style": "instant", "from": "gallop", "to": "trot", "safe": True,
                                            "control": False}]}))
    out = tmp_path / "run"
    rc = cli.main(["drive", "--command", "0:0.1,3:0.45", "--seconds", "6", "--speed-table", str(table),
                   "--transitions", str(trans), "--modes", "walk,trot,gallop", "--no-video", "--dwell", "1",
                   "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "drive.json").read_text())
    assert doc["status"] == "complete"
    assert doc["selector_switches"] == [{"t": 3.0, "from": "gallop", "to": "trot"}]
    names = {r["controller"] for r in doc["controllers"]}
    assert names == {"selector", "fixed walk", "fixed trot", "fixed gallop", "threshold walk/trot/gallop"}
    for f in ("controllers.csv", "speed_table.json", "speed.png", "selector_plan.npz",
              "recordings/selector_seed0.npz"):
        assert (out / f).stat().st_size > 0, f
    sel = next(r for r in doc["controllers"] if r["controller"] == "selector")
    assert sel["falls"] == 0 and sel["switches"] == 1 and 0 < sel["energy_per_m_j"] < 1e4
    assert "switches to trot at 3.00 s" in capsys.readouterr().out


def test_checkpoint_mid_blend_and_frequency_change_resumes_bit_for_bit():
    cfg = SimConfig(seconds=3.0, switch_blend_cycles=1.0)  # a 50-step blend from step 120
    scheds = [Schedule(((0, parse_mode("bound")), (120, TROT)))] * 2
    freqs = [[(0, 2.0), (140, 2.6)], [(0, 1.5)]]
    full = Simulation(cfg, scheds, [0, 1], frequencies=freqs).run().recordings()
    ck = Simulation(cfg, scheds, [0, 1], frequencies=freqs).run(150).checkpoint()
    resumed = Simulation(cfg, scheds, [0, 1], frequencies=freqs).restore(ck).run().recordings()
    for a, b in zip(full, resumed):
        assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.cpg_x, b.cpg_x)


def test_python_drive_config_gives_the_cli_run(tmp_path):
    import cpg_mj

    table = tmp_path / "speed.json"
    table.write_text(json.dumps(_table().to_dict()))
    trans = tmp_path / "transitions.json"
    trans.write_text(json.dumps({"pairs": [{"style": "instant", "from": "gallop", "to": "trot", "safe": True,
                                            "control": False}]}))
    dc = cpg_mj.DriveConfig(command="0:0.1,3:0.45", seconds=6.0, speed_table=str(table), transitions=str(trans),
                            modes=("walk", "trot", "gallop"), dwell_s=1.0)
    res = cpg_mj.drive(dc)
    assert res["safe"] == {("gallop", "trot")} and res["sim"].seconds == 6.0
    assert res["settings"]["config"]["dwell_s"] == 1.0
    assert cli.main(["drive", "--command", "0:0.1,3:0.45", "--seconds", "6", "--speed-table", str(table),
                     "--transitions", str(trans), "--modes", "walk,trot,gallop", "--no-video", "--dwell", "1",
                     "--quiet", "--out", str(tmp_path / "run")]) == 0
    doc = json.loads((tmp_path / "run" / "drive.json").read_text())
    assert doc["settings"]["config"] == res["settings"]["config"]
    assert [r["work_j"] for r in doc["runs"]] == [r["work_j"] for r in res["metrics"]]  # bit for bit


def test_the_selector_takes_any_safe_route_and_never_stays_where_it_cannot_reach():
    from cpg_mj.studies.routes import next_mode, safe_route

    t = _table()
    among = list(t.modes)
    assert safe_route({("walk", "gallop"), ("gallop", "trot")}, among, "walk", "trot") == ["walk", "gallop", "trot"]
    assert safe_route({("trot", "walk")}, among, "walk", "trot") is None
    # walk cannot reach 0.45; only trot can, two safe switches away: go there through gallop
    assert t.reach("walk", 0.45) is None
    assert next_mode(t, 0.45, "walk", among, {("walk", "gallop"), ("gallop", "trot")}, 0.0) == "gallop"
    # the preferred mode has no safe route but another that reaches the command does: take it
    t2 = SpeedTable(robot="toy", modes=("walk", "trot", "gallop"), frequencies=(1.0, 2.0, 3.0),
                    speed=np.array([[0.1, 0.12, 0.14], [0.15, 0.3, 0.6], [0.2, 0.3, 0.5]]), cot=np.ones((3, 3)),
                    criterion=np.array([[0.5, 0.5, 0.5], [0.9, 0.9, 0.9], [0.2, 0.2, 0.2]]),
                    upright=np.ones((3, 3), dtype=bool))
    assert next_mode(t2, 0.4, "walk", among, {("walk", "gallop")}, 0.0) == "gallop"
    # a mode that reaches the command and is not beaten by more than the hysteresis is kept
    assert next_mode(t2, 0.4, "gallop", among, {("gallop", "trot")}, 0.8) is None
    assert next_mode(t2, 0.4, "gallop", among, {("gallop", "trot")}, 0.5) == "trot"
