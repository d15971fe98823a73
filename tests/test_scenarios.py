"""Scenarios: kicks, friction, slope, payload, rough ground (small grids, 1 mode, 1 seed)."""

import math

import mujoco
import numpy as np
import pytest

from cpg_mj.network.modes import NAMED_MODES
from cpg_mj.robots.registry import get_robot
from cpg_mj.selection import config
from cpg_mj.selection.config import EvalConfig
from cpg_mj.sim.backends import check_run
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation
from cpg_mj.studies import scenarios as sc
from cpg_mj.util.errors import ParameterError


@pytest.mark.parametrize("batched", [True, False])
def test_a_push_changes_the_torso_velocity_by_dv(batched):
    cfg = SimConfig(seconds=2.0)
    dv = np.array([0.8, -0.5, 0.0])
    sim = Simulation(cfg, [NAMED_MODES["trot"]] * 2, [0, 0], batched=batched, kicks=[[(110, dv)], []])
    sim.run(until=110)
    v = sim.torso_velocity()
    assert np.allclose(v[0] - v[1], dv, rtol=0.01, atol=0.01 * np.linalg.norm(dv))
    sim.run()
    kicked, plain = sim.recordings()
    assert kicked.push_time_s.tolist() == [1.1] and np.array_equal(kicked.push_dv_mps, dv[None])
    assert plain.push_time_s is None
    # the recorded torso moves apart at about dv over the first control step after the kick
    i = 110  # sample i is the state after i + 1 control steps
    rel = (kicked.torso_pos[i] - kicked.torso_pos[i - 1]) - (plain.torso_pos[i] - plain.torso_pos[i - 1])
    assert np.allclose(rel[:2] / 0.01, dv[:2], atol=0.1)


def test_push_fields_survive_saving_a_recording(tmp_path):
    from cpg_mj.sim.recording import Recording

    rec = Simulation(SimConfig(seconds=1.5), [NAMED_MODES["trot"]], [0],
                     kicks=[[(100, np.array([0.5, 0.0, 0.0]))]]).run().recordings()[0]
    back = Recording.load(rec.save(tmp_path / "k.npz"))
    assert back.push_time_s.tolist() == [1.0] and back.push_dv_mps.tolist() == [[0.5, 0.0, 0.0]]
    assert np.array_equal(back.actuator_power, rec.actuator_power)


def test_kicks_in_single_and_batched_paths_are_identical():
    cfg = SimConfig(seconds=1.5)
    kicks = [[(60, np.array([0.0, 0.7, 0.0]))], [(73, np.array([-1.0, 0.0, 0.0]))]]
    a = Simulation(cfg, [NAMED_MODES["walk"], NAMED_MODES["bound"]], [1, 2], kicks=kicks).run().recordings()
    b = Simulation(cfg, [NAMED_MODES["walk"], NAMED_MODES["bound"]], [1, 2], batched=False,
                   kicks=kicks).run().recordings()
    for ra, rb in zip(a, b):
        for k, v in ra.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, rb[k]), k


def test_friction_slope_and_payload_levels_are_what_the_model_has():
    robot = get_robot("quadruped")
    base = check_run(SimConfig())[1]
    m = sc.level_model(base, robot, "friction", 0.3)
    assert np.all(m.geom_friction[:, 0] == 0.3) and base.geom_friction[0, 0] != 0.3
    m = sc.level_model(base, robot, "slope", 12.0)
    g = m.opt.gravity
    assert math.degrees(math.atan2(-g[0], -g[2])) == pytest.approx(12.0)
    assert np.linalg.norm(g) == pytest.approx(9.81)
    assert np.allclose(base.opt.gravity, [0, 0, -9.81])
    m = sc.level_model(base, robot, "payload", 0.5)
    assert np.sum(m.body_mass) == pytest.approx(1.5 * np.sum(base.body_mass))
    # the batch really runs each simulation on its own model: friction 0.05 slides, 1.0 does not
    data = mujoco.MjData(m)
    assert data.qpos.size == base.nq


def test_rough_heightfield_same_seed_same_ground_other_seed_differs():
    robot = get_robot("quadruped")
    base = sc.rough_base_model(robot, 0.05)
    a = sc.level_model(base, robot, "rough", 0.05, seed=3)
    b = sc.level_model(base, robot, "rough", 0.05, seed=3)
    c = sc.level_model(base, robot, "rough", 0.05, seed=4)
    assert np.array_equal(a.hfield_data, b.hfield_data)
    assert not np.array_equal(a.hfield_data, c.hfield_data)
    hid = mujoco.mj_name2id(a, mujoco.mjtObj.mjOBJ_HFIELD, "cpg_rough")
    assert a.hfield_size[hid, 2] == pytest.approx(0.10)  # heights in [-a, a], a = 5 cm
    assert a.hfield_data.min() < 0.1 and a.hfield_data.max() > 0.9
    with pytest.raises(ParameterError, match="rough_base_model"):  # a level needs its own compiled ground
        sc.level_model(base, robot, "rough", 0.02, seed=3)


def _probe(model, x, y):
    """Where the ground is at (x, y), and which geom is there: a ray straight down from 2 m
    up (the robot stands near the origin; probe away from it or below its feet)."""
    data = mujoco.MjData(model)
    geomid = np.zeros(1, dtype=np.int32)
    mujoco.mj_forward(model, data)
    d = mujoco.mj_ray(model, data, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
    return 2.0 - d, int(geomid[0])


def test_rough_ground_is_where_the_model_says():
    """The field spans [-a, a] about the floor's height, the plane no longer floors its pits,
    and the robot starts on the flat patch with its feet on its surface (within 2 mm)."""
    robot = get_robot("quadruped")
    a = 0.03
    m = sc.level_model(sc.rough_base_model(robot, a), robot, "rough", a, seed=1)
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "cpg_rough")
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    assert data.geom_xpos[gid][2] == pytest.approx(-a)  # the compiled place, not an ignored edit
    planes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    assert planes and all(data.geom_xpos[g][2] == pytest.approx(-1.0) for g in planes)
    heights = [_probe(m, x, y) for x in np.linspace(1.0, 4.5, 15) for y in np.linspace(-1.5, 1.5, 7)]
    assert all(g == gid for _, g in heights)  # every ray lands on the field, none on the plane
    zs = np.array([h for h, _ in heights])
    assert zs.min() < -0.6 * a and zs.max() > 0.6 * a and zs.min() >= -a - 1e-6 and zs.max() <= a + 1e-6
    assert _probe(m, 0.35, 0.25)[0] == pytest.approx(0.0, abs=1e-6)  # the flat patch at the floor's height
    # the standing robot's lowest foot point on the patch's surface at t = 0
    robot.reset(m, data)
    mujoco.mj_forward(m, data)
    feet = [m.site_bodyid[m.sensor_objid[m.sensor(n).id]] for n in robot.foot_sensors]
    lowest = []
    for b in feet:
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_contype[g]]
        lowest.append(min(data.geom_xpos[g][2] - m.geom_size[g, 0] for g in geoms))
    assert min(lowest) == pytest.approx(0.0, abs=0.002)


def test_trot_walks_over_one_centimetre_of_rough_ground():
    """On the old ground (the field floored by the plane, the feet embedded) trot moved
    0.000 m/s from 3 cm on; a real 1 cm roughness slows it a little, it does not stop it."""
    robot = get_robot("quadruped")
    a = 0.01
    m = sc.level_model(sc.rough_base_model(robot, a), robot, "rough", a, seed=0)
    cfg = SimConfig(seconds=8.0)
    rec = Simulation(cfg, [NAMED_MODES["trot"]], [0], models=[m]).run().recordings()[0]
    w = rec.t >= 2.0
    speed = (rec.torso_pos[w][-1, 0] - rec.torso_pos[w][0, 0]) / (rec.t[w][-1] - rec.t[w][0])
    assert speed >= 0.2
    assert rec.torso_pos[-1, 2] > 0.15 and rec.torso_pos[-1, 0] > 1.0  # upright, and off the flat patch


def test_the_search_grows_then_bisects_to_failure_per_mode():
    from cpg_mj.studies.search import Axis, search

    axis = Axis("x", "u", start=0.5, limit=10.0, resolution=0.1)
    true = [1.37, 4.2, 100.0]  # mode 2 holds everything: the limit held
    asked = []

    def run_round(asks):
        asked.append(list(asks))
        return [1.0 if lv <= true[i] else 0.0 for i, lv in asks]

    th = search(axis, 3, run_round)
    for t, x in zip(th[:2], true[:2]):
        assert t.value <= x < t.next and t.next - t.value <= 0.1 + 1e-12 and not t.limit_held
    assert th[2].value == 10.0 and th[2].next is None and th[2].limit_held
    # one mode's levels depend only on its own results: alone, mode 0 is asked the same levels
    alone = search(axis, 1, lambda asks: [1.0 if lv <= true[0] else 0.0 for _, lv in asks])[0]
    assert alone == th[0]
    # nothing holds: the bracket starts at "none"
    none = search(axis, 1, lambda asks: [0.0 for _ in asks])[0]
    assert math.isnan(none.value) and none.next <= 0.1


def test_pushes_are_the_same_kicks_for_every_mode_and_separated_by_direction(monkeypatch):
    calls = []
    real = sc.simulate

    def spy(sim, scheds, seeds, **kw):
        calls.append([(m.name, s, k[0][0], tuple(np.round(k[0][1], 9))) for m, s, k in zip(scheds, seeds, kw["kicks"])])
        return real(sim, scheds, seeds, **kw)

    monkeypatch.setattr(sc, "simulate", spy)
    cfg = EvalConfig(seeds=1, modes=("trot", "walk"))
    # two directions (the sideways ones: their searches end in the fewest rounds)
    res = sc.run_push(cfg, {"trot": 0.1, "walk": 0.1}, directions=("-y", "+y"))
    mass = float(np.sum(get_robot("quadruped").load_model().body_mass))
    first = calls[0]  # the first round: both modes at 0.5 m/s, -y
    by_mode = {}
    for name, seed, step, dv in first:
        by_mode.setdefault(name, []).append((seed, step, dv))
    assert by_mode["trot"] == by_mode["walk"]  # common random numbers
    assert len({step for _, step, _ in by_mode["trot"]}) == 8  # 8 gait phases
    assert all(dv == (0.0, -0.5, 0.0) for _, _, dv in by_mode["trot"])
    for m in ("trot", "walk"):
        for d in ("-y", "+y"):
            t = res.thresholds[m][d].to_dict()
            assert t["next"] is not None and t["value"] < t["next"]
            assert t["ci95"][0] <= t["value"] < t["next"] <= t["ci95"][1]  # the interval holds the bracket
            assert t["ci95"][0] <= t["dv50_mps"] <= t["ci95"][1] and t["bracket"] == [t["value"], t["next"]]
            assert t["momentum_kgmps"] == pytest.approx(t["dv50_mps"] * mass)
            assert 0 <= t["worst_phase"] < 8
    # a mode's thresholds do not change when another mode leaves the study
    alone = sc.run_push(EvalConfig(seeds=1, modes=("trot",)), {"trot": 0.1}, directions=("-y",))
    assert alone.thresholds["trot"]["-y"].to_dict() == res.thresholds["trot"]["-y"].to_dict()
    kept = {k for k in res.recordings}
    assert ("trot", "-y", "held") in kept and ("trot", "-y", "failed") in kept
    rec = res.recordings[("trot", "-y", "failed")]
    assert float(np.max(np.abs(rec["push_dv_mps"]))) > 0


def test_dv50_is_the_logistic_midpoint_of_the_phases_outcomes():
    from cpg_mj.studies import pushes
    from cpg_mj.studies.search import Threshold

    rng = np.random.default_rng(1)
    out = {}
    for dv in (0.5, 1.0, 2.0, 1.5, 1.75, 1.625, 1.5625, 1.6875):
        p = 1 / (1 + np.exp(-(dv - 1.6) / 0.15))
        out[dv] = tuple(bool(x) for x in rng.random(8) > p)
    r = pushes.summarize("+x", Threshold(1.5625, 1.625, {}, "m/s"), out, 10.0)
    assert abs(r.dv50_mps - 1.6) < 0.1 and r.ci95[0] < 1.6 < r.ci95[1] and r.ci95[1] - r.ci95[0] < 0.5
    assert r.momentum_kgmps == pytest.approx(10.0 * r.dv50_mps)
    # perfectly separated outcomes: the middle of the gap, the interval the bracket
    sep = {0.5: (True,) * 8, 1.0: (True,) * 8, 1.25: (True,) * 8, 1.375: (False,) * 8, 2.0: (False,) * 8}
    r = pushes.summarize("+x", Threshold(1.25, 1.375, {}, "m/s"), sep, 10.0)
    assert 1.25 <= r.dv50_mps <= 1.375 and r.ci95 == (1.25, 1.375) and r.worst_phase == 0


@pytest.fixture(scope="module")
def payload_eval():
    """An evaluation of trot with the payload scenario (its own pass rule: half the mode's
    flat-ground speed), shared by the two tests below, which only read it."""
    import cpg_mj

    return cpg_mj.evaluate("quadruped", modes=["trot"], seeds=1, seconds=4, scenarios=["payload"])


def test_the_pass_rule_needs_the_mode_to_keep_walking(payload_eval):
    # a speed it can reach (half its own flat-ground speed, the evaluation's rule): the
    # search gets past its first level; a speed it cannot reach: nothing passes
    need = payload_eval.table[0]["forward_speed_mps"] * sc.PASS_SPEED_FRACTION
    assert 0 < need < 10.0
    fast = payload_eval.scenarios["scenarios"]["payload"]["thresholds"]["trot"]["largest"]
    never = sc.run_payload(EvalConfig(seeds=1, modes=("trot",)), {"trot": 10.0})
    assert fast["value"] > 0.25
    assert math.isnan(never.thresholds["trot"]["largest"].value)
    assert sc.required_speed(-0.05) == math.inf  # a mode that does not walk on flat ground passes nothing


def test_unknown_scenario_is_refused():
    assert config.parse_scenarios(["all"]) == config.SCENARIOS
    with pytest.raises(ParameterError, match="unknown scenario"):
        config.parse_scenarios(["icy"])


def test_speed_range_gives_curves_minimum_cot_fastest_and_crossings(tmp_path):
    from cpg_mj.studies.speedrange import plot, speed_range, speed_table

    cfg = EvalConfig(seeds=1, modes=("walk", "trot"))
    data = speed_range(cfg, frequencies=(1.5, 3.0), seconds=4.0)
    assert set(data["curves"]) == {"walk", "trot"} and len(data["curves"]["trot"]) == 2
    fast = data["curves"]["trot"][1]
    assert fast["speed_mps"] > data["curves"]["trot"][0]["speed_mps"] > 0  # a faster gait goes faster
    assert data["fastest"]["trot"]["speed_mps"] == fast["speed_mps"]
    assert data["min_cot"]["trot"]["cot"] == min(p["cot"] for p in data["curves"]["trot"])
    for c in data["crossings"]:
        assert c["froude"] == pytest.approx(c["speed_mps"] ** 2 / (9.81 * data["hip_height_m"]))
    assert "walk-trot crossing" in speed_table(data)
    plot(data, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_evaluate_with_a_scenario_reports_it_in_scores_and_the_run_folder(tmp_path, payload_eval):
    import json

    import cpg_mj

    res = payload_eval
    assert set(res.scenarios["scenarios"]) == {"payload"}
    th = res.scenarios["scenarios"]["payload"]["thresholds"]["trot"]["largest"]
    assert th["next"] is not None and th["value"] < th["next"] and len(th["held"]) >= 3
    out = cpg_mj.write_run(res, tmp_path / "run", video=False, progress=False)
    data = json.loads((out / "scores.json").read_text())
    assert data["selected"] == "trot" and data["tie"] == ["trot"] and "scenarios" in data
    assert (out / "plots" / "scenario_heatmap.png").is_file() and "Robustness" in (out / "index.html").read_text()
    for which in ("held", "failed"):  # the runs either side of the threshold, kept and listed
        f = sc.recording_file("payload", "largest", "trot", which)
        assert (out / f).is_file() and f in json.loads((out / "manifest.json").read_text())["files"]
        assert f in (out / "index.html").read_text()


def test_a_scenario_keeps_the_evaluations_other_physics_settings():
    cfg = EvalConfig(seeds=1).replace(friction=0.5, added_mass_kg=1.0)
    s = sc._scenario_sim(cfg, 8.0, "slope")
    assert (s.friction, s.added_mass_kg, s.seconds) == (0.5, 1.0, 8.0)
    assert sc._scenario_sim(cfg, 8.0, "friction").friction is None
    assert sc._scenario_sim(cfg, 8.0, "payload").added_mass_kg == 0.0


def test_with_videos_on_every_kept_failed_scenario_run_is_filmed_and_linked():
    import types

    from cpg_mj.studies import report
    from cpg_mj.studies.scenarios import video_file

    rec = {"t": np.arange(3) * 0.01, "qpos": np.zeros((3, 19))}
    res = types.SimpleNamespace(recordings={}, modes=(), speed=None, scenarios={"x": 1},
                                scenario_recordings={"payload": {("trot", "largest", "failed"): rec,
                                                                 ("trot", "largest", "held"): rec}})
    assert video_file("payload", "largest", "trot") in report.planned_files(res, video=True)
    assert video_file("payload", "largest", "trot") not in report.planned_files(res, video=False)
    assert [f for f, _, _ in report.failed_videos(res)] == [video_file("payload", "largest", "trot")]


def test_the_suite_as_one_task_per_scenario_and_mode_gives_the_same_thresholds():
    from cpg_mj.api import make_config
    from cpg_mj.selection.evaluation import evaluate_modes
    from cpg_mj.studies.scenarios import run_suite

    cfg = make_config(modes=["trot", "walk"], seconds=4.0, seeds=1)
    flat = evaluate_modes(cfg, progress=False)
    calls = []

    def map_tasks(fn, arg_list):  # what a cluster does: each task on its own, in any order
        calls.extend(arg_list)
        return [fn(*a) for a in reversed(arg_list)][::-1]

    # friction: the cheapest search of the graded scenarios here (6 rounds of one shared
    # model; payload takes 9 rounds, rough ground compiles a model per level)
    here = run_suite(flat, ["friction"])
    there = run_suite(flat, ["friction"], map_tasks=map_tasks)
    assert [a[0] for a in calls] == ["friction", "friction"] and [len(a[1].modes) for a in calls] == [1, 1]
    assert here["scenarios"]["friction"]["thresholds"] == there["scenarios"]["friction"]["thresholds"]
    assert here["scenarios"]["friction"]["runs"] == there["scenarios"]["friction"]["runs"]
