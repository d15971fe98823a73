"""cpg-mj bench's bookkeeping: alternation, medians and spreads, and a ratio above 1.05
reported as a measurement fault, never as a result. Timings are replaced by fixed
sequences (no test times anything); one tiny real run checks the JSON keys."""

import json
import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.scale import bench, motion


class FakeClock:
    """The time the fake runners spend: a runner at speed ``x`` (steps/s) advancing ``n``
    control steps adds ``n * 5 * nsim / x`` seconds (5 substeps per control step)."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def fake_runner(kind, speeds, calls, clock, nsim, setup=0.0):
    """A runner of one speed per round (``speeds``), logging each advance in ``calls``."""
    it = iter(speeds)

    def start():
        x = next(it)
        clock.t += setup

        def advance(n):
            calls.append(kind)
            clock.t += n * 5 * nsim / x
        return advance
    return start


def stub_motion(monkeypatch):
    """No replay check or count of MuJoCo's work (the fake runners make no simulation)."""
    monkeypatch.setattr(motion, "check", lambda sim: {"same_physics": True, "physics_per_step": {
        k: {"solver_iterations": 1.0, "contacts": 2.0} for k in ("motion", "standing")}})


def fake_runners(monkeypatch, limits, pipes, calls, clock, nsim=32):
    monkeypatch.setattr(bench, "_limit_runner", lambda *a, **k: fake_runner("L", limits, calls, clock, nsim))
    monkeypatch.setattr(bench, "_pipeline_runner", lambda *a, **k: fake_runner("P", pipes, calls, clock, nsim))
    monkeypatch.setattr(bench, "_open_loop_sim", lambda *a, **k: None)
    monkeypatch.setattr(bench, "_replay_runner", lambda sim, per_step=False: None)  # no replay: L and P only
    stub_motion(monkeypatch)
    real = bench.limit_and_pipeline
    monkeypatch.setattr(bench, "limit_and_pipeline", lambda *a, **k: real(*a, clock=clock, **k))


def test_slices_alternate_and_the_ratio_is_the_median_of_per_round_ratios(monkeypatch):
    calls, clock = [], FakeClock()
    fake_runners(monkeypatch, [100.0, 50.0, 100.0, 100.0, 100.0], [80.0, 90.0, 70.0, 75.0, 85.0], calls, clock)
    m = bench.limit_and_pipeline("quadruped", 32, 2 * bench.SLICE_STEPS + 10, rounds=5)
    # three slices a round, the order reversed every slice and the first one every round
    assert calls[:9] == ["L", "P", "P", "L", "L", "P", "P", "L", "L"] and len(calls) == 30
    assert calls[6:12] == ["P", "L", "L", "P", "P", "L"]
    assert m["per_round"]["ratio"] == pytest.approx([0.8, 1.8, 0.7, 0.75, 0.85])
    assert m["ratio"] == pytest.approx(0.8)  # one noisy round (1.8) does not move the median
    assert m["limit_steps_per_s"] == pytest.approx(100.0) and m["pipeline_steps_per_s"] == pytest.approx(80.0)
    sp = m["spread"]["ratio"]
    assert sp["min"] == pytest.approx(0.7) and sp["max"] == pytest.approx(1.8)
    assert sp["q1"] <= sp["median"] <= sp["q3"]
    assert "fault" not in m


def test_the_pipelines_setup_counts_and_the_limits_does_not(monkeypatch):
    calls, clock = [], FakeClock()
    steps = 32 * 5 * 100  # 100 control steps of 32 simulations, 5 substeps
    monkeypatch.setattr(bench, "_limit_runner", lambda *a, **k: fake_runner("L", [100.0], calls, clock, 32, setup=9.0))
    pipe = fake_runner("P", [100.0], calls, clock, 32, setup=steps / 100.0)  # as long to make as to run
    m = bench.limit_and_pipeline("quadruped", 32, 100, rounds=1, pipeline=pipe, clock=clock)
    assert m["limit_steps_per_s"] == pytest.approx(100.0) and m["ratio"] == pytest.approx(0.5)


def test_a_ratio_above_the_fault_line_is_a_fault_not_a_result(monkeypatch):
    calls, clock = [], FakeClock()
    fake_runners(monkeypatch, [50.0, 60.0, 55.0], [80.0, 70.0, 66.0], calls, clock, nsim=128)
    m = bench.limit_and_pipeline("quadruped", 128, 10, rounds=3)
    assert m["ratio"] is None
    assert "measurement fault" in m["fault"] and "1.20" in m["fault"] and "3 rounds" in m["fault"]
    assert m["spread"]["ratio"]["median"] == pytest.approx(1.2)  # the spread is still reported


def stub_rest(monkeypatch):
    monkeypatch.setattr(bench, "cpg_cost_us", lambda batch, steps=2000: 1.0)
    monkeypatch.setattr(bench, "video_cost", lambda robot, seconds: {
        "wall_s_per_s": 0.3, "render_ms_per_frame": 10.0, "encode_ms_per_frame": 3.0})


def test_run_never_reports_a_faulty_ratio_as_pipeline_over_limit(monkeypatch):
    calls, clock = [], FakeClock()
    # size 32 honest (0.75), size 128 faulty (1.5)
    limits, pipes = iter([[100.0] * 3, [40.0] * 3]), iter([[75.0] * 3, [60.0] * 3])
    monkeypatch.setattr(bench, "_limit_runner", lambda r, n, *a, **k: fake_runner("L", next(limits), calls, clock, n))
    monkeypatch.setattr(bench, "_pipeline_runner", lambda r, n, *a, **k: fake_runner("P", next(pipes), calls, clock, n))
    for name, value in (("_open_loop_sim", lambda *a, **k: None), ("_replay_runner", lambda sim: None)):
        monkeypatch.setattr(bench, name, value)
    stub_motion(monkeypatch)
    real = bench.limit_and_pipeline
    monkeypatch.setattr(bench, "limit_and_pipeline", lambda *a, **k: real(*a, clock=clock, **k))
    stub_rest(monkeypatch)
    out = bench.run(sizes=(32, 128), rounds=3, commands=(), say=lambda s: None, closed_loop_sims=0)
    assert out["pipeline_over_limit"] == pytest.approx(0.75) and out["best_batch"] == 32
    assert out["sizes"]["128"]["ratio"] is None and "128" in out["faults"]
    json.dumps(out)

    limits, pipes = iter([[40.0] * 3] * 2), iter([[60.0] * 3] * 2)
    said = []
    out = bench.run(sizes=(32, 128), rounds=3, commands=(), say=said.append, closed_loop_sims=0)
    assert out["pipeline_over_limit"] is None and out["best_batch"] is None
    assert "measurement fault" in out["pipeline_over_limit_fault"]
    assert any("MEASUREMENT FAULT" in s for s in said) and any("no valid measurement" in s for s in said)


def test_the_closed_loop_headline_is_its_best_valid_size_at_32_or_more(monkeypatch):
    """Each closed-loop size is measured and kept; the headline is the best valid ratio at
    32 or more simulations (a faulty size never), and a size below 32 only without one."""
    ratios = {8: 0.95, 32: 0.7, 128: 0.85, 256: None}
    done = []

    def fake_closed_loop(robot, n, steps, rounds):
        done.append(n)
        m = {"ratio": ratios[n], "limit_steps_per_s": 100.0, "pipeline_steps_per_s": 70.0,
             "spread": {"ratio": {"min": 0.6, "max": 0.9}, "pipeline_steps_per_s": {"min": 60.0, "max": 80.0}}}
        if ratios[n] is None:
            m["fault"] = "a busy machine"
        return m

    monkeypatch.setattr(bench, "closed_loop", fake_closed_loop)
    monkeypatch.setattr(bench, "_measure_sizes", lambda *a, **k: None)
    monkeypatch.setattr(bench, "_best_batch", lambda out: out.update(pipeline_over_limit=None,
                                                                     pipeline_over_limit_fault="none measured"))
    stub_rest(monkeypatch)
    said = []
    out = bench.run(sizes=(), rounds=3, commands=(), say=said.append, closed_loop_sims=(8, 32, 128, 256))
    assert done == [8, 32, 128, 256] and list(out["closed_loop_sizes"]) == ["8", "32", "128", "256"]
    assert out["closed_loop_best_batch"] == 128 and out["closed_loop_over_limit"] == 0.85
    assert any("128 sims, closed loop / limit = 0.85" in line and "256 sims fault" in line for line in said)
    ratios[128] = None
    out = bench.run(sizes=(), rounds=3, commands=(), say=lambda s: None, closed_loop_sims=(8, 32, 128))
    assert out["closed_loop_best_batch"] == 32 and out["closed_loop_over_limit"] == 0.7
    out = bench.run(sizes=(), rounds=3, commands=(), say=lambda s: None, closed_loop_sims=8)
    assert out["closed_loop_best_batch"] == 8 and out["closed_loop_over_limit"] == 0.95


def test_tiny_real_bench_json_keeps_its_keys():
    res = subprocess.run([sys.executable, "-m", "cpg_mj", "bench", "--json", "--steps", "10", "--sizes", "1,2",
                          "--rounds", "2", "--video-seconds", "0.2", "--commands", "none"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    for k in ("robot", "control_steps", "machine", "sizes", "best_batch", "pipeline_over_limit", "limit_steps_per_s",
              "pipeline_steps_per_s", "cpg_us_per_network_step", "video_wall_s_per_s", "closed_loop_over_limit",
              "pipeline_over_replay", "closed_loop_over_replay"):
        assert k in out, k
    for n in ("1", "2"):
        m = out["sizes"][n]
        assert {"limit_steps_per_s", "pipeline_steps_per_s", "ratio", "spread", "rounds"} <= set(m)
        assert m["rounds"] == 2 and len(m["per_round"]["ratio"]) == 2
        assert m["ratio"] is None or m["ratio"] <= bench.FAULT_RATIO
    assert out["pipeline_over_limit"] is None or out["pipeline_over_limit"] <= bench.FAULT_RATIO
    assert out["video_per_frame"]["render_ms_per_frame"] > 0 and out["video_per_frame"]["encode_ms_per_frame"] > 0
    assert out["commands"] == {}


def test_the_closed_loop_steers_every_step_and_its_replay_check_can_fail():
    """The closed loop changes the frequency as it goes (it is not the open-loop run), the
    replay of its controls gives its motion, and a changed control is caught."""
    S = bench.closed_loop_run("quadruped", 2, 120)
    assert np.unique(np.round(S.net.dt[:, 0], 12)).size == 2 and not np.allclose(S.net.dt, S.net.dt[0])
    assert motion.matches(S)
    S.rec.a["ctrl"][1, 80, 0] += 1e-3
    assert not motion.matches(S)


def test_closed_loop_bookkeeping_uses_the_same_alternation(monkeypatch):
    calls, clock = [], FakeClock()
    fake_runners(monkeypatch, [100.0, 100.0, 100.0], [1.0] * 3, calls, clock)
    monkeypatch.setattr(bench, "_closed_loop_runner", lambda *a, **k: fake_runner("C", [70.0, 90.0, 80.0], calls,
                                                                                  clock, 32))
    monkeypatch.setattr(bench, "closed_loop_run", lambda *a, **k: None)
    m = bench.closed_loop("quadruped", 32, 10, rounds=3)
    assert calls == ["L", "C", "C", "L", "L", "C"]
    assert m["ratio"] == pytest.approx(0.8) and m["same_physics"] is True


REPLAYS = {
    # the replay in slices: pipeline / replay is the median of 60/80, 80/100, 70/100
    "replay": ("Q", [80.0, 100.0, 100.0], {"ratio_to_replay": 0.75, "replay_steps_per_s": 100.0}),
    # one call per control step: MuJoCo's own cost of it (/ limit), and the pipeline's on top
    "step_replay": ("R", [90.0, 80.0, 100.0], {"step_replay_over_limit": 0.9, "ratio_to_step_replay": 0.7,
                                               "step_replay_steps_per_s": 90.0}),
}


@pytest.mark.parametrize("kind", list(REPLAYS))
def test_each_replay_is_timed_every_slice_and_gives_its_ratios(monkeypatch, kind):
    calls, clock = [], FakeClock()
    fake_runners(monkeypatch, [100.0] * 3, [60.0, 80.0, 70.0], calls, clock)
    letter, speeds, expect = REPLAYS[kind]
    m = bench.limit_and_pipeline("quadruped", 32, 10, rounds=3, **{kind: fake_runner(letter, speeds, calls, clock, 32)})
    assert calls == ["L", letter, "P", "P", letter, "L", "L", letter, "P"]
    assert {k: m[k] for k in expect} == pytest.approx(expect)
    assert m["ratio"] == pytest.approx(0.7)
    other = next(e for k, (_, _, e) in REPLAYS.items() if k != kind)
    assert not set(other) & set(m)  # only the replay given is reported


def test_the_step_replay_calls_mujoco_once_per_control_step_on_the_same_motion(monkeypatch):
    from cpg_mj.sim import backends

    S = bench.closed_loop_run("quadruped", 2, 30)
    nsteps, real, states = [], backends.rollout, []
    monkeypatch.setattr(backends, "rollout", lambda b, n, *a: nsteps.append(n) or real(b, n, *a)
                        or states.append(np.array(b.bind("qpos"))))
    start = bench._replay_runner(S, per_step=True)
    advance = start()
    advance(20)
    advance(10)
    assert nsteps == [S.plan.substeps] * 30
    assert np.array_equal(np.stack(states, axis=1), S.rec.a["qpos"])  # the pipeline's motion, step by step
    with pytest.raises(StopIteration):  # one call per control step of the run, no more
        advance(1)


def test_the_open_loop_replay_steps_the_same_motion_in_slices():
    S = bench._open_loop_sim("quadruped", 3, bench.SLICE_STEPS + 20)
    assert motion.matches(S)
    advance = bench._replay_runner(S)()
    advance(bench.SLICE_STEPS)
    advance(20)
    with pytest.raises(StopIteration):  # the replay holds exactly the run's slices
        advance(1)


def test_the_held_pipeline_is_one_run_stopped_at_each_slice_end_with_its_controls_computed_ahead(monkeypatch):
    import threading

    from cpg_mj.sim.backends import CHUNK_STEPS
    from cpg_mj.sim.simulation import Simulation

    cfg, modes, _ = bench._runs("quadruped", 3, 2 * CHUNK_STEPS + 50)
    threads, real = [], Simulation._controls
    monkeypatch.setattr(Simulation, "_controls", lambda self, *a: threads.append(threading.current_thread().name)
                        or real(self, *a))
    S = Simulation(cfg, modes, [0, 1, 2])
    advance = bench._held_run(S)
    for goal in (CHUNK_STEPS, 2 * CHUNK_STEPS, 2 * CHUNK_STEPS + 50):
        advance(goal - S.k)
        assert S.k == goal  # held where asked, not run on
    # the first chunk's in turn, the next ones in the look-ahead thread, as in one run
    assert threads == ["cpg-mj-bench-run"] + ["cpg-mj-controls_0"] * 2
    ref = Simulation(cfg, modes, [0, 1, 2]).run()
    assert all(np.array_equal(S.rec.a[k], ref.rec.a[k]) for k in ref.rec.a)  # the same run
    with pytest.raises(RuntimeError, match="ended"):
        advance(1)
    with pytest.raises(RuntimeError, match="past the slice end"):  # a slice end inside a chunk
        bench._held_run(Simulation(cfg, modes, [0, 1, 2]))(CHUNK_STEPS // 2)


def test_mujocos_work_per_step_is_its_solver_iterations_and_contacts_counted_step_by_step():
    import mujoco

    S = bench._open_loop_sim("quadruped", 2, 40)
    got = motion.per_step(S)
    spec, m = S.plan.robot, S.plan.model
    ctrl = motion.controls(S)
    iters, contacts = {"motion": [], "standing": []}, {"motion": [], "standing": []}
    for i in range(S.n):  # one plain MjData per simulation, stepped one physics step at a time
        for kind in iters:
            d = mujoco.MjData(m)
            if kind == "motion":
                d.qpos[:], d.qvel[:], d.ctrl[:] = S.plan.qpos0[i], S.plan.qvel0[i], S.plan.ctrl0[i]
                mujoco.mj_forward(m, d)
            else:
                mujoco.mj_resetDataKeyframe(m, d, m.key(spec.home_key).id)
            for c in ctrl[i]:
                d.ctrl[:] = c if kind == "motion" else spec.neutral_ctrl()
                mujoco.mj_step(m, d)
                iters[kind].append(d.solver_niter.sum())
                contacts[kind].append(d.ncon)
    for kind in iters:
        assert got[kind] == {"solver_iterations": pytest.approx(np.mean(iters[kind]), rel=1e-12),
                             "contacts": pytest.approx(np.mean(contacts[kind]), rel=1e-12)}
    assert got["motion"]["solver_iterations"] != got["standing"]["solver_iterations"]  # they can tell apart
    assert motion.check(S) == {"same_physics": True, "physics_per_step": got}  # one replay serves both


def test_the_scaling_comparison_counts_nan_as_equal_and_any_other_bit_as_different():
    from cpg_mj.scale.scaling import same

    a = {"walk": {"forward": {"value": float("nan"), "held": {0.1: 1.0}}}, "trot": {"forward": {"value": 0.3}}}
    b = {"trot": {"forward": {"value": 0.3}}, "walk": {"forward": {"value": float("nan"), "held": {0.1: 1.0}}}}
    assert a != b and same(a, b)  # == says NaN differs from itself; the thresholds are the same
    c = {**b, "trot": {"forward": {"value": 0.3 + 1e-16 * 0.3 * 4}}}
    assert not same(a, c)
