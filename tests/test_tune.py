"""Tuned gaits: per-simulation mappings, gaits.toml, the search, matched-speed evaluation."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from cpg_mj.robots.legs import LegMapping, MappingBatch, leg_targets
from cpg_mj.selection.config import paper_modes
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies import matched
from cpg_mj.studies.gaits import Gait, GaitsError, GaitTable, gaits_text, read_gaits, servo_model, write_gaits
from cpg_mj.studies.tune import Run, measure_runs, objective, run_tune, summarise
from cpg_mj.studies.tune_config import TuneConfig, tune_config
from cpg_mj.util.errors import ParameterError

MODES = {m.name: m for m in paper_modes()}


def test_a_batch_of_mappings_gives_each_row_its_own_mapping():
    maps = [LegMapping(0.3, 0.5, 0.8), LegMapping(0.2, 0.3, 0.6, "sine"), LegMapping(0.1, 0.2, 0.5)]
    rng = np.random.default_rng(1)
    x, v = rng.normal(size=(3, 4)), rng.normal(size=(3, 4))
    hip, knee = leg_targets(MappingBatch.of(maps), x, v, 1.0, 1.0, 0.7)
    for i, m in enumerate(maps):
        h1, k1 = leg_targets(m, x[i:i + 1], v[i:i + 1], 1.0, 1.0, 0.7)
        assert np.array_equal(hip[i:i + 1], h1) and np.array_equal(knee[i:i + 1], k1)


def test_per_simulation_mappings_match_separate_runs_bit_for_bit():
    maps = [LegMapping(0.3, 0.5, 0.8), LegMapping(0.2, 0.3, 0.6, "sine")]
    modes = [MODES["trot"], MODES["walk"]]
    both = simulate(SimConfig(seconds=1.5), modes, [0, 1], mappings=maps)
    for i in range(2):
        alone = simulate(SimConfig(seconds=1.5, mapping=maps[i]), [modes[i]], [i])[0]
        assert np.array_equal(both[i]["qpos"], alone["qpos"])
    with pytest.raises(ParameterError, match="one LegMapping per simulation"):
        simulate(SimConfig(seconds=0.5), modes, [0, 1], mappings=maps[:1])


def test_servo_scale_changes_only_hip_and_knee_gains():
    cfg = SimConfig()
    robot = cfg.robot
    base = robot.load_model()
    m = servo_model(robot, 2.0, base)
    ids = np.concatenate([robot.layout.hip_ids, robot.layout.knee_ids])
    other = np.setdiff1d(np.arange(base.nu), ids)
    assert np.allclose(m.actuator_gainprm[ids, 0], 2 * base.actuator_gainprm[ids, 0])
    assert np.allclose(m.actuator_biasprm[ids, 2], math.sqrt(2) * base.actuator_biasprm[ids, 2])
    assert np.array_equal(m.actuator_gainprm[other], base.actuator_gainprm[other])
    assert np.array_equal(base.actuator_gainprm[ids, 0], robot.load_model().actuator_gainprm[ids, 0])


def _table():
    g1 = Gait("trot", 0.4, LegMapping(0.3, 0.35, 0.65), 2.2, 1.0, {"cot": 0.6, "feasible": True})
    g2 = Gait("walk", 0.4, LegMapping(0.2, 0.4, 0.8, "sine"), 1.7)
    return GaitTable("quadruped", (g1, g2), {"seeds": [1000, 1001], "budget": 8})


def test_gaits_file_reads_back_equal(tmp_path):
    t = _table()
    write_gaits(tmp_path / "g.toml", t, header="a header\nline two")
    back = read_gaits(tmp_path / "g.toml")
    assert back == t
    assert back.gaits[0].found == t.gaits[0].found and back.tuning_seeds == (1000, 1001)
    assert back.get("walk", 0.4).mapping.shape == "sine" and back.get("walk", 0.5) is None


def test_a_hand_written_gaits_file_takes_the_robots_mapping_for_what_it_leaves_out(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text('robot = "go1"\n[[gait]]\nmode = "trot"\nspeed_mps = 0.3\nfrequency_hz = 2.5\nknee_lift = 0.3\n')
    default = LegMapping(0.21, 0.5, 0.66)
    g = read_gaits(p, default).gaits[0]
    assert g.mapping == dataclasses.replace(default, knee_lift=0.3) and g.stiffness_scale == 1.0


@pytest.mark.parametrize("text, match", [
    ('robot = "q"\n', "no \\[\\[gait\\]\\]"),
    ('[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz=2\n', "needs robot"),
    ('robot="q"\n[[gait]]\nmode="trot"\nspeed_mps=0.3\n', "needs 'frequency_hz'"),
    ('robot="q"\n[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz=2\nhip=1\n', "unknown key 'hip'"),
    ('robot="q"\n[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz="2"\n', "must be a number"),
    ('robot="q"\n[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz=2\nduty_factor=1.5\n', "duty_factor"),
    ('robot="q"\n[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz=2\n'
     '[[gait]]\nmode="trot"\nspeed_mps=0.3\nfrequency_hz=3\n', "given twice"),
])
def test_a_bad_gaits_file_is_refused_in_one_line(tmp_path, text, match):
    p = tmp_path / "g.toml"
    p.write_text(text)
    with pytest.raises(GaitsError, match=match) as e:
        read_gaits(p)
    assert "\n" not in str(e.value)


def test_the_objective_puts_any_fall_above_any_standing_gait_and_penalises_the_speed_miss():
    tc = TuneConfig(modes=("trot",), speeds=(0.4,), budget=8, popsize=4)
    up = {"upright": True, "speed_mps": 0.4, "cot": 9.0, "cot_positive": 1, "cot_electrical": 1,
          "slip_ratio": 0.05, "footfall_error": 0.0, "heading_deg": 1.0}
    fell = dict(up, upright=False, cot=0.1)
    assert summarise([fell, up], 0.4, tc)["objective"] > summarise([up, up], 0.4, tc)["objective"]
    on = summarise([up], 0.4, tc)
    off = summarise([dict(up, speed_mps=0.3)], 0.4, tc)
    assert on["feasible"] and not off["feasible"] and off["objective"] > on["objective"]
    slips = summarise([dict(up, slip_ratio=0.3)], 0.4, tc)
    assert not slips["feasible"] and slips["objective"] > on["objective"]
    assert objective(on, 0.4, tc) == 9.0


def _small(**kw):
    base = dict(modes=("trot",), speeds=(0.3,), budget=8, popsize=4, seeds=1, run_s=3.0, settle_s=1.0)
    base.update(kw)
    return TuneConfig(**base)


@pytest.fixture(scope="module")
def small_tune():
    """``run_tune(_small())``, shared by the tests that only read it."""
    return run_tune(_small())


def test_a_search_is_repeatable_and_does_not_depend_on_the_other_searches(small_tune):
    alone = small_tune
    again = run_tune(_small())
    with_others = run_tune(_small(modes=("walk", "trot"), speeds=(0.3, 0.5)))
    g = alone["gaits"].get("trot", 0.3)
    assert g == again["gaits"].get("trot", 0.3) == with_others["gaits"].get("trot", 0.3)
    assert g.found == with_others["gaits"].get("trot", 0.3).found
    assert len(alone["searches"][0]["history"]) == 8
    # the first candidate is the starting gait: the robot's mapping
    first = alone["searches"][0]["history"][0]["values"]
    m = _small().sim.mapping
    assert math.isclose(first["hip_amplitude"], m.hip_amplitude) and math.isclose(first["duty_factor"],
                                                                                   m.duty_factor)


def test_the_gait_found_is_the_cheapest_feasible_candidate_evaluated(small_tune):
    res = small_tune
    h = res["searches"][0]["history"]
    feas = [e for e in h if e["feasible"]]
    best = res["searches"][0]["best"]
    if feas:
        assert best["feasible"] and best["cot"] == min(e["cot"] for e in feas)
    else:
        assert not best["feasible"] and best["objective"] == min(e["objective"] for e in h)


def test_tune_settings_are_checked():
    with pytest.raises(ParameterError, match="params"):
        _small(params=("hip_amplitude", "nope"))
    with pytest.raises(ParameterError, match="budget"):
        _small(budget=3)
    with pytest.raises(ParameterError, match="speeds"):
        _small(speeds=(0.3, 0.3))
    assert tune_config({"tune.budget": 16, "tune.popsize": 4}).generations == 4


def _rows(cots: dict, eligible=()):
    rows = []
    for name, vals in cots.items():
        rows.append({"mode": name, "eligible": name in eligible, "cot": [float(np.mean(vals)), 0.0],
                     "per_seed": {"cot": list(vals)}})
    return rows


def test_the_selection_is_the_cheapest_eligible_mode_or_a_tie():
    rows = _rows({"a": [1.0, 1.1, 1.0, 1.05, 0.98], "b": [1.5, 1.6, 1.55, 1.52, 1.58],
                  "c": [1.02, 1.08, 1.03, 1.01, 1.0], "d": [0.2] * 5}, eligible=("a", "b", "c"))
    sel = matched.select_speed(rows)
    assert sel["selected"] == "a" and set(sel["tie"]) == {"a", "c"} and not sel["decided"]
    by = {r["mode"]: r for r in rows}
    assert by["b"]["excludes_zero"] and not by["c"]["excludes_zero"] and by["d"]["excludes_zero"] is None
    assert matched.select_speed(_rows({"a": [1.0] * 5}))["selected"] is None


def test_matched_evaluation_refuses_the_tuning_seeds():
    t = _table()
    with pytest.raises(GaitsError, match="used to tune"):
        matched.MatchedConfig(sim=SimConfig(seconds=3.0), gaits=dataclasses.replace(t, tune={"seeds": [3]}))
    with pytest.raises(GaitsError, match="not 'go1'"):
        matched.MatchedConfig(sim=SimConfig(robot="go1", seconds=3.0), gaits=t)
    with pytest.raises(ParameterError, match="seeds"):
        matched.MatchedConfig(sim=SimConfig(seconds=3.0), gaits=t, seeds=3)


def test_matched_evaluation_runs_each_mode_with_its_own_gait():
    t = _table()
    cfg = matched.MatchedConfig(sim=SimConfig(seconds=3.0), gaits=t, seeds=5, settle_s=1.0)
    res = matched.run_matched(cfg)
    rows = {r["mode"]: r for r in res["speeds"][0]["rows"]}
    ref = measure_runs(SimConfig(seconds=3.0), [Run(MODES["walk"], 2, t.get("walk", 0.4).mapping, 1.7)], 1.0)[0]
    assert rows["walk"]["per_seed"]["cot"][2] == ref["cot"]
    assert set(rows) == {"trot", "walk"} and all(r["n"] == 5 for r in rows.values())
    sel = res["speeds"][0]["selection"]
    assert sel["selected"] is None or rows[sel["selected"]]["eligible"]


def test_gaits_text_writes_exact_numbers():
    t = GaitTable("quadruped", (Gait("trot", 0.1 + 0.2, LegMapping(1 / 3, 0.4, 0.7), 2.0 / 3),))
    assert "0.30000000000000004" in gaits_text(t)


def test_tune_then_evaluate_at_matched_speeds_from_the_command_line(tmp_path, capsys):
    from cli_helpers import one_line_error, run

    out = tmp_path / "t"
    rc, so, _ = run(capsys, "tune", "--modes", "trot,walk", "--speeds", "0.3", "--budget", "4", "--popsize", "4",
                    "--seeds", "1", "--run-seconds", "3", "--set", "tune.settle_s=1", "--quiet", "--out", out)
    assert rc == 0 and "gaits.toml" in so
    for f in ("gaits.toml", "tune.json", "tune.csv", "table.md", "convergence.png", "summary.txt", "manifest.json"):
        assert (out / f).is_file(), f
    table = read_gaits(out / "gaits.toml")
    assert table.modes == ("trot", "walk") and table.tuning_seeds == (1000,)
    m = tmp_path / "m"
    rc, so, _ = run(capsys, "evaluate", "--gaits", out / "gaits.toml", "--seconds", "3", "--no-video", "--quiet",
                    "--out", m)
    assert rc in (0, 1) and "0.3 m/s" in so
    for f in ("matched.json", "matched.csv", "matched.md", "cot_speed.png", "plots/footfalls_0.3.png"):
        assert (m / f).is_file(), f
    rc, _, err = run(capsys, "evaluate", "--gaits", out / "gaits.toml", "--speeds", "0.5", "--seconds", "3",
                     "--no-video", "--quiet", "--out", tmp_path / "m2")
    assert rc == 2 and "no gait at 0.5 m/s" in one_line_error(err) and not (tmp_path / "m2").exists()
    rc, _, err = run(capsys, "evaluate", "--gaits", out / "gaits.toml", "--criterion", "score", "--quiet")
    assert rc == 2 and "criterion" in one_line_error(err)
    rc, _, err = run(capsys, "evaluate", "--gaits", tmp_path / "missing.toml", "--quiet")
    assert rc == 2 and "missing.toml" in one_line_error(err)


def test_the_api_tunes_and_evaluates_at_matched_speeds_as_the_command_line_does(tmp_path, capsys):
    from cli_helpers import run

    import cpg_mj

    res = cpg_mj.tune(modes=["trot"], speeds=(0.3,), budget=4, popsize=4, seeds=1, run_s=3.0, settle_s=1.0)
    out = tmp_path / "t"
    rc, _, _ = run(capsys, "tune", "--modes", "trot", "--speeds", "0.3", "--budget", "4", "--popsize", "4",
                   "--seeds", "1", "--run-seconds", "3", "--set", "tune.settle_s=1", "--quiet", "--out", out)
    assert rc == 0 and read_gaits(out / "gaits.toml") == res["gaits"]
    m = cpg_mj.evaluate(gaits=res["gaits"], seconds=3.0)
    assert [sp["speed_mps"] for sp in m["speeds"]] == [0.3] and m["speeds"][0]["rows"][0]["n"] == 5
    with pytest.raises(ParameterError, match="give gaits"):
        cpg_mj.evaluate(speeds=(0.3,))


def test_a_hand_written_gaits_file_for_a_description_robot_runs_the_same_way(capsys, tmp_path):
    from pathlib import Path

    from cli_helpers import run

    root = Path(__file__).resolve().parents[1]
    gaits = root / "experiments" / "gaits" / "go1_by_hand.toml"
    rc, so, _ = run(capsys, "evaluate", "--robot", root / "assets" / "robots" / "go1.toml", "--gaits", gaits,
                    "--speeds", "0.3", "--seconds", "3", "--no-video", "--quiet", "--out", tmp_path / "m")
    assert rc in (0, 1) and "### 0.3 m/s" in so
    doc = json.loads((tmp_path / "m" / "matched.json").read_text())
    rows = {r["mode"]: r for r in doc["speeds"][0]["rows"]}
    assert set(rows) == {"trot", "walk"} and rows["walk"]["gait"]["duty_factor"] == 0.75
    assert rows["walk"]["gait"]["knee_lift"] == 0.4  # the robot's own, left out of the file


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_a_killed_search_on_a_cluster_resumes_without_losing_finished_tasks(tmp_path, capsys, monkeypatch):
    """The populations that finished before the kill are read back, the rest run, and the
    gaits are those of an uninterrupted run here."""
    from cli_helpers import run

    from cpg_mj.scale.cluster import TASKS
    from cpg_mj.studies import tune as tune_module

    argv = ["tune", "--modes", "trot", "--speeds", "0.3", "--budget", "8", "--popsize", "4", "--seeds", "1",
            "--run-seconds", "3", "--set", "tune.settle_s=1", "--quiet"]
    out = tmp_path / "c"

    def killed(*a, **k):
        raise KeyboardInterrupt  # killed after every task finished, before the files

    monkeypatch.setattr(tune_module, "write_tune", killed)
    rc, _, _ = run(capsys, *argv, "--workers", "1", "--out", out)
    assert rc == 130 and len(list((out / TASKS).glob("*.pkl"))) == 2  # two generations, one task each
    monkeypatch.undo()
    rc, _, err = run(capsys, *argv[:-1], "--workers", "1", "--out", out)
    assert rc == 0 and "resumed: 2 finished tasks reused, 0 run" in err
    assert not (out / TASKS).exists()
    rc, _, _ = run(capsys, *argv, "--out", tmp_path / "here")
    assert (out / "gaits.toml").read_text() == (tmp_path / "here" / "gaits.toml").read_text()


def test_a_one_parameter_search_is_a_line_search_that_closes_in_on_the_best():
    from cpg_mj.studies.tune import LineSearch

    ls = LineSearch(5)
    for _ in range(6):
        xs = ls.ask()
        assert all(0.0 <= x[0] <= 1.0 for x in xs) and len(xs) == 5
        ls.tell(xs, [(x[0] - 0.3141) ** 2 for x in xs])
    assert abs(ls.best[1] - 0.3141) < 0.01
    res = run_tune(_small(params=("frequency_hz",), budget=8))
    assert res["gaits"].tune["optimiser"] == "line search" and len(res["searches"][0]["history"]) == 8
    g = res["gaits"].get("trot", 0.3)
    assert g.mapping == _small().sim.mapping  # only the frequency was searched
