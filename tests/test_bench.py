"""cpg-mj bench's bookkeeping: alternation, medians and spreads, and a ratio above 1.05
reported as a measurement fault, never as a result. Timings are replaced by fixed
sequences (no test times anything); one tiny real run checks the JSON keys."""

import json
import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.scale import bench


def fake_runners(monkeypatch, limits, pipes, calls):
    def runner(kind, values):
        it = iter(values)

        def make(robot, nsim, control_steps, nthread=0):
            def once():
                calls.append(kind)
                return next(it)
            return once
        return make

    monkeypatch.setattr(bench, "_limit_runner", runner("L", limits))
    monkeypatch.setattr(bench, "_pipeline_runner", runner("P", pipes))
    monkeypatch.setattr(bench, "_open_loop_sim", lambda *a, **k: None)
    monkeypatch.setattr(bench, "_replay_runner", lambda sim: None)  # no replay: the order above is L and P only
    monkeypatch.setattr(bench, "replay_matches", lambda sim: True)


def test_rounds_alternate_and_the_ratio_is_the_median_of_per_round_ratios(monkeypatch):
    calls = []
    fake_runners(monkeypatch, [100.0, 50.0, 100.0, 100.0, 100.0], [80.0, 90.0, 70.0, 75.0, 85.0], calls)
    m = bench.limit_and_pipeline("quadruped", 32, 10, rounds=5)
    assert calls == ["L", "P", "P", "L", "L", "P", "P", "L", "L", "P"]
    assert m["per_round"]["ratio"] == pytest.approx([0.8, 1.8, 0.7, 0.75, 0.85])
    assert m["ratio"] == pytest.approx(0.8)  # one noisy round (1.8) does not move the median
    assert m["limit_steps_per_s"] == 100.0 and m["pipeline_steps_per_s"] == 80.0
    sp = m["spread"]["ratio"]
    assert sp["min"] == pytest.approx(0.7) and sp["max"] == pytest.approx(1.8)
    assert sp["q1"] <= sp["median"] <= sp["q3"]
    assert "fault" not in m


def test_a_ratio_above_the_fault_line_is_a_fault_not_a_result(monkeypatch):
    calls = []
    fake_runners(monkeypatch, [50.0, 60.0, 55.0], [80.0, 70.0, 66.0], calls)
    m = bench.limit_and_pipeline("quadruped", 128, 10, rounds=3)
    assert m["ratio"] is None
    assert "measurement fault" in m["fault"] and "1.20" in m["fault"] and "3 rounds" in m["fault"]
    assert m["spread"]["ratio"]["median"] == pytest.approx(1.2)  # the spread is still reported


def stub_rest(monkeypatch):
    monkeypatch.setattr(bench, "cpg_cost_us", lambda batch, steps=2000: 1.0)
    monkeypatch.setattr(bench, "video_cost", lambda robot, seconds: {
        "wall_s_per_s": 0.3, "render_ms_per_frame": 10.0, "encode_ms_per_frame": 3.0})


def test_run_never_reports_a_faulty_ratio_as_pipeline_over_limit(monkeypatch):
    calls = []
    # size 32 honest (0.75), size 128 faulty (1.5)
    fake_runners(monkeypatch, [100.0] * 3 + [40.0] * 3, [75.0] * 3 + [60.0] * 3, calls)
    stub_rest(monkeypatch)
    out = bench.run(sizes=(32, 128), rounds=3, commands=(), say=lambda s: None, closed_loop_sims=0)
    assert out["pipeline_over_limit"] == pytest.approx(0.75) and out["best_batch"] == 32
    assert out["sizes"]["128"]["ratio"] is None and "128" in out["faults"]
    json.dumps(out)

    calls.clear()
    fake_runners(monkeypatch, [40.0] * 6, [60.0] * 6, calls)
    said = []
    out = bench.run(sizes=(32, 128), rounds=3, commands=(), say=said.append, closed_loop_sims=0)
    assert out["pipeline_over_limit"] is None and out["best_batch"] is None
    assert "measurement fault" in out["pipeline_over_limit_fault"]
    assert any("MEASUREMENT FAULT" in s for s in said) and any("no valid measurement" in s for s in said)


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
    assert bench.replay_matches(S)
    S.rec.a["ctrl"][1, 80, 0] += 1e-3
    assert not bench.replay_matches(S)


def test_closed_loop_bookkeeping_uses_the_same_alternation(monkeypatch):
    calls = []
    fake_runners(monkeypatch, [100.0, 100.0, 100.0], [1.0] * 3, calls)
    it = iter([70.0, 90.0, 80.0])
    monkeypatch.setattr(bench, "_closed_loop_runner", lambda *a, **k: (lambda: (calls.append("C"), next(it))[1]))
    monkeypatch.setattr(bench, "closed_loop_run", lambda *a, **k: None)
    monkeypatch.setattr(bench, "replay_matches", lambda sim: True)
    m = bench.closed_loop("quadruped", 32, 10, rounds=3)
    assert calls == ["L", "C", "C", "L", "L", "C"]
    assert m["ratio"] == pytest.approx(0.8) and m["same_physics"] is True


def test_the_replay_is_timed_every_round_and_gives_the_ratio_to_the_same_motion(monkeypatch):
    calls = []
    fake_runners(monkeypatch, [100.0] * 3, [60.0, 80.0, 70.0], calls)
    it = iter([80.0, 100.0, 100.0])
    m = bench.limit_and_pipeline("quadruped", 32, 10, rounds=3, replay=lambda: (calls.append("Q"), next(it))[1])
    assert calls == ["L", "Q", "P", "P", "Q", "L", "L", "Q", "P"]
    assert m["ratio_to_replay"] == pytest.approx(0.75) and m["replay_steps_per_s"] == 100.0
    assert m["ratio"] == pytest.approx(0.7)


def test_the_open_loop_replay_steps_the_same_motion():
    S = bench._open_loop_sim("quadruped", 3, 60)
    assert bench.replay_matches(S) and bench._replay_runner(S)() > 0


def test_the_scaling_comparison_counts_nan_as_equal_and_any_other_bit_as_different():
    from cpg_mj.scale.scaling import same

    a = {"walk": {"forward": {"value": float("nan"), "held": {0.1: 1.0}}}, "trot": {"forward": {"value": 0.3}}}
    b = {"trot": {"forward": {"value": 0.3}}, "walk": {"forward": {"value": float("nan"), "held": {0.1: 1.0}}}}
    assert a != b and same(a, b)  # == says NaN differs from itself; the thresholds are the same
    c = {**b, "trot": {"forward": {"value": 0.3 + 1e-16 * 0.3 * 4}}}
    assert not same(a, c)
