"""Mode-to-mode transitions in physics (cpg_mj.studies.transitions)."""

import json

import numpy as np
import pytest

from cpg_mj import cli
from cpg_mj.network.cpg import CPGNetwork, run_network
from cpg_mj.network.modes import PAPER_MODES, parse_mode
from cpg_mj.network.params import CPGParams
from cpg_mj.network.phase import circular_error
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation, simulate
from cpg_mj.studies.paper import FIG6_SCHEDULE, FIG6_STEPS, relock_report
from cpg_mj.studies.transitions import TransitionConfig, measure_run, relock_cycles, run_transitions
from cpg_mj.util.errors import ModeError

PAPER = CPGParams()
BOUND, MODE4, TROT = (parse_mode(n) for n in ("bound", "mode4", "trot"))


def _paper_relock():
    sched = parse_schedule(FIG6_SCHEDULE)
    rec = run_network(PAPER, sched, FIG6_STEPS)
    rows = relock_report(PAPER, sched, FIG6_STEPS, rec)
    return rec, {r["mode"]: r["relock_cycles"] for r in rows}


def test_relock_measure_reproduces_the_paper_table_on_the_paper_run():
    rec, paper = _paper_relock()
    dt = PAPER.dt
    for mode, s0, s1 in ((MODE4, 1500, 2000), (TROT, 2000, 3000)):
        got = relock_cycles(rec["x"][:s1], 0.0, dt, s0 * dt, mode.intended_lags, PAPER.period)
        assert got == pytest.approx(paper[mode.name], abs=1e-9)


@pytest.fixture(scope="module")
def study():
    tc = TransitionConfig(modes=(BOUND, MODE4, TROT), seeds=1, phases=2, before_s=2.5, after_s=5.0,
                          diagonal=False)
    return run_transitions(tc)


def test_network_relock_in_physics_runs_agrees_with_cpg_mj_paper(study):
    """Bound -> mode 4 and mode 4 -> trot, instant switch, every switch phase: the network's
    own relock (same measure, on the x_i of the physics run) is within one cycle of the
    paper's table (the measure advances by one LF cycle per event; the physics runs use
    another network step, start state and switch phase)."""
    _, paper = _paper_relock()
    for a, b in (("bound", "mode4"), ("mode4", "trot")):
        runs = [r for r in study.runs if r["style"] == "instant" and r["from"] == a and r["to"] == b]
        assert len(runs) == 2
        for r in runs:
            assert r["relock_network_cycles"] is not None
            assert abs(r["relock_network_cycles"] - paper[b]) <= 1.0, (a, b, r["phase"], r["relock_network_cycles"])


def test_switches_fall_at_the_wanted_phases_and_robot_stays_up(study):
    for r in study.runs:
        assert circular_error(r["switch_phase"], r["phase"]) <= 0.021  # one control step is 0.02 cycles
        assert r["switch_t"] >= 2.5
    assert {(p["style"], p["from"], p["to"]) for p in study.pairs} == {
        (s, a, b) for s in ("instant", "blend") for a in ("bound", "mode4", "trot")
        for b in ("bound", "mode4", "trot") if a != b}
    # the network (open loop) relocks after every switch of these pairs
    assert all(r["relock_network_cycles"] is not None for r in study.runs)


def test_physics_relock_is_measured_from_the_recorded_footfalls():
    cfg = SimConfig(seconds=9.0)
    ks = 300
    switched, stayed = simulate(cfg, [Schedule(((0, BOUND), (ks, TROT))), Schedule.constant(BOUND)], [0, 0])
    real = measure_run(switched, ks, TROT, cfg, 4.0)
    assert real["upright"] and real["relock_physics_cycles"] is not None
    assert 0 < real["relock_physics_cycles"] < 10
    # the same run with the footfalls of a robot that kept bounding: its network relocks, its feet never do
    legs_kept = switched.replace(foot_contact=stayed.foot_contact)
    m = measure_run(legs_kept, ks, TROT, cfg, 4.0)
    assert m["relock_physics_cycles"] is None
    assert m["relock_network_cycles"] == real["relock_network_cycles"]
    # and the network of the bound run never takes trot's lags
    assert measure_run(stayed, ks, TROT, cfg, 4.0)["relock_network_cycles"] is None


def test_fractional_coefficients_and_blended_switch():
    net = CPGNetwork(PAPER, [PAPER_MODES[0], PAPER_MODES[0]])
    net.step(10)
    twin = CPGNetwork(PAPER, [PAPER_MODES[0], PAPER_MODES[0]])
    twin.step(10)
    net.set_modes(PAPER_MODES[1], ids=[0])
    twin.set_coeffs(PAPER_MODES[1].array, ids=[0])  # integers through the new path
    net.step(50)
    twin.step(50)
    assert np.array_equal(net.x, twin.x)
    twin.set_coeffs(0.5 * PAPER_MODES[1].array, ids=[1])
    assert np.array_equal(twin.coeffs[1], 0.5 * PAPER_MODES[1].array)
    for bad in (np.full((4, 2), 1.5), np.full((4, 2), np.nan), np.zeros((3, 2))):
        with pytest.raises(ModeError):
            twin.set_coeffs(bad, ids=[0])
    with pytest.raises(ModeError):
        net.set_modes(np.full((1, 4, 2), 0.5))  # set_modes stays integer-only

    cfg = SimConfig(seconds=3.0, switch_blend_cycles=0.5)  # 25 control steps at 2 Hz, 100 Hz
    sim = Simulation(cfg, [Schedule(((0, BOUND), (150, TROT)))], [0])
    sim.run(until=160)
    mid = sim.net.coeffs[0].copy()
    assert np.all(np.abs(mid) <= 1) and not np.all(np.isin(mid, (-1, 0, 1)))
    sim.run()
    assert np.array_equal(sim.net.coeffs[0], TROT.array)
    rec = sim.recordings()[0]
    assert rec.mode_index[149] == 0 and rec.mode_index[150] == 1


def test_cli_tiny_run_writes_its_files(tmp_path, capsys):
    out = tmp_path / "tr"
    rc = cli.main(["transitions", "--modes", "trot,bound", "--seeds", "1", "--phases", "1",
                   "--before", "2", "--after", "4", "--quiet", "--out", str(out)])
    assert rc == 0
    for f in ("transitions.json", "transitions.csv", "runs.csv", "summary.txt",
              "heatmap_relock.png", "heatmap_tilt.png", "heatmap_falls.png"):
        assert (out / f).stat().st_size > 0, f
    doc = json.loads((out / "transitions.json").read_text())
    assert len(doc["runs"]) == 2 * 4  # 2 styles x (2 pairs + 2 controls) x 1 seed x 1 phase
    assert {(p["from"], p["to"]) for p in doc["pairs"] if not p["control"]} == {("trot", "bound"), ("bound", "trot")}
    for r in doc["runs"]:
        assert r["relock_physics_cycles"] is None or r["relock_physics_cycles"] > 0
    assert "safe" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["--modes", "trot"], ["--modes", "trot,nope"], ["--seeds", "0"], ["--phases", "17"], ["--blend", "0"],
    ["--blend", "nan"], ["--before", "0.5"], ["--after", "1"], ["--set", "seeds=2"], ["--modes", "trot,trot"],
    ["--set", "switch_blend_cycles=1"], ["--set", "seconds=5"],
])
def test_cli_bad_input_is_one_line_exit_2(argv, tmp_path, capsys):
    rc = cli.main(["transitions", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("cpg-mj: error:") and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_every_target_passes_its_own_relock_test_on_its_control_runs():
    """A fixed 0.05-cycle tolerance sits at some modes' steady-state error, so a mode that
    never switched would "never relock"; against its own steady band (leave one out) every
    control run relocks at once, and a real switch is still judged."""
    walk, trot = parse_mode("walk"), parse_mode("trot")
    tc = TransitionConfig(modes=(walk, trot), seeds=1, phases=4, before_s=2.5, after_s=5.0)
    res = run_transitions(tc)
    for p in res.pairs:
        if p["control"]:
            assert p["false_fail_rate"] is not None and p["false_fail_rate"] <= 0.05, p
            assert 0 < p["band_physics_cycles"] < 0.25
    for r in res.runs:
        assert r["band_physics_cycles"] > 0
        if r["from"] == r["to"] and r["upright"]:
            assert r["relock_physics_cycles"] is not None and r["relock_physics_cycles"] <= tc.safe_cycles
    # the band is the target's: every run into walk is judged against walk's band
    bands = {r["band_physics_cycles"] for r in res.runs if r["to"] == "walk" and r["from"] == "trot"
             and r["style"] == "instant"}
    assert len(bands) == 1


def test_transitions_as_tasks_give_the_same_runs():
    tc = TransitionConfig(modes=(parse_mode("walk"), parse_mode("trot")), seeds=1, phases=1, before_s=2.5,
                          after_s=4.0, batch=3)
    seen = []

    def map_tasks(fn, arg_list):
        seen.append(len(arg_list))
        return [fn(*a) for a in arg_list]

    here, there = run_transitions(tc), run_transitions(tc, map_tasks=map_tasks)
    assert seen == [4] and len(there.runs) == len(here.runs) == 8  # 4 pairs x 2 styles, 3 per batch
    for a, b in zip(here.runs, there.runs):
        assert {k: v for k, v in a.items() if not k.startswith("_")} == {k: v for k, v in b.items()
                                                                         if not k.startswith("_")}


def test_a_control_run_that_lost_its_footfalls_does_not_open_the_band():
    from cpg_mj.studies.transitions import apply_relock

    tc = TransitionConfig(modes=(parse_mode("walk"), parse_mode("trot")), seeds=1, phases=3)
    steady = (np.arange(8.0), np.full(8, 0.05))
    lost = (np.arange(8.0), np.array([0.05, np.inf, np.inf, np.inf, 0.05, 0.05, 0.05, 0.05]))
    runs = [{"style": "instant", "from": "trot", "to": "trot", "_physics_errors": e} for e in (steady, steady, lost)]
    runs.append({"style": "instant", "from": "walk", "to": "trot", "_physics_errors": (np.arange(8.0), np.full(8, 0.3))})
    apply_relock(runs, tc)
    assert all(np.isfinite(r["band_physics_cycles"]) for r in runs)
    assert runs[0]["relock_physics_cycles"] is not None and runs[2]["relock_physics_cycles"] is not None
    assert runs[3]["relock_physics_cycles"] is None  # a real miss is still a miss
