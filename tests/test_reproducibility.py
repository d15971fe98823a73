"""Same inputs, same numbers: processes, threads, order, checkpoints; faults recorded, not scored."""

import json
import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.metrics.measures import compute_metrics
from cpg_mj.network.modes import NAMED_MODES, PAPER_MODES
from cpg_mj.network.schedule import parse_schedule
from cpg_mj.selection.evaluation import EvalConfig
from cpg_mj.selection.scoring import score
from cpg_mj.sim import simulation as sim_mod
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation, simulate
from cpg_mj.studies.evaluate import run_evaluation


def _equal_recordings(a, b):
    for ra, rb in zip(a, b):
        for k, v in ra.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, rb[k]), k
            else:
                assert v == rb[k] or (v != v and rb[k] != rb[k]), k


@pytest.mark.parametrize("batched", [True, False])
def test_checkpoint_file_resumes_bit_for_bit(tmp_path, batched):
    cfg = SimConfig(seconds=3.0)
    scheds = [NAMED_MODES["bound"], parse_schedule("0:trot,220:mode4")]
    full = simulate(cfg, scheds, [5, 6], batched=batched)
    first = Simulation(cfg, scheds, [5, 6], batched=batched).run(130)
    path = tmp_path / "ckpt.npz"
    first.save_checkpoint(path)
    with np.load(path) as ck:
        resumed = Simulation(cfg, scheds, [5, 6], batched=batched).restore(dict(ck)).run()
    _equal_recordings(full, resumed.recordings())


def test_checkpoint_from_batch_resumes_in_single_path():
    cfg = SimConfig(seconds=2.0)
    full = simulate(cfg, [NAMED_MODES["walk"]], [3], batched=False)
    ck = Simulation(cfg, [NAMED_MODES["walk"]], [3], batched=True).run(77).checkpoint()
    resumed = Simulation(cfg, [NAMED_MODES["walk"]], [3], batched=False).restore(ck).run()
    _equal_recordings(full, resumed.recordings())


def test_thread_count_and_mode_order_change_nothing():
    cfg = SimConfig(seconds=2.0)
    modes = list(PAPER_MODES)
    seeds = list(range(8))
    two = simulate(cfg, modes, seeds, nthread=2)
    one = simulate(cfg, modes, seeds, nthread=1)
    rev = simulate(cfg, modes[::-1], seeds[::-1], nthread=2)[::-1]
    _equal_recordings(two, one)
    _equal_recordings(two, rev)


def test_evaluation_is_the_same_at_one_and_two_threads():
    base = dict(sim=SimConfig(seconds=4.0), seeds=1)
    a = run_evaluation(EvalConfig(**base), progress=False, nthread=1)
    b = run_evaluation(EvalConfig(**base), progress=False, nthread=2)
    assert json.dumps(a.rows) == json.dumps(b.rows)


def test_same_command_twice_gives_identical_scores(tmp_path):
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        # two modes: the same command in two processes is the point, not the number of modes
        res = subprocess.run([sys.executable, "-m", "cpg_mj", "evaluate", "--seconds", "3.5", "--seeds", "1",
                              "--set", 'modes=["mode3", "trot"]', "--no-video", "--quiet", "--out", str(out)],
                             capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, res.stderr
        outs.append(json.loads((out / "scores.json").read_text()))
    assert outs[0] == outs[1]
    assert (tmp_path / "a" / "scores.csv").read_text() == (tmp_path / "b" / "scores.csv").read_text()
    ra = np.load(tmp_path / "a" / "recordings" / "mode3_seed0.npz")
    rb = np.load(tmp_path / "b" / "recordings" / "mode3_seed0.npz")
    for k in ra.files:
        assert np.array_equal(ra[k], rb[k], equal_nan=ra[k].dtype.kind == "f"), k


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("batched", [True, False])
@pytest.mark.parametrize("compiled", [True, False])
def test_non_finite_control_is_a_failed_run_never_a_result(monkeypatch, bad, batched, compiled):
    """MuJoCo zeroes all controls on NaN and clamps inf silently; we refuse both, in the
    compiled leg mapping (a non-finite network output reaching it) and in numpy's (a
    non-finite hip target)."""
    calls = {"k": 0}

    def first_step(x):
        k0, calls["k"] = calls["k"], calls["k"] + x.shape[0]
        return k0

    if compiled:
        real = sim_mod.kernels.controls

        def poisoned(mapping, x, v, *args):
            # called once per chunk of control steps: x is (steps, simulations, 4)
            k0, x = first_step(x), x.copy()
            for j in range(x.shape[0]):
                if k0 + j >= 40:  # control step 41 on: simulation 1's third CPG output
                    x[j, 1, 2] = bad
            return real(mapping, x, v, *args)

        monkeypatch.setattr(sim_mod.kernels, "controls", poisoned)
    else:
        real = sim_mod.leg_targets

        def poisoned(mapping, x, v, amplitude, omega, ramp=1.0, radius_cap=None):
            hip, knee = real(mapping, x, v, amplitude, omega, ramp, radius_cap)
            k0, hip = first_step(hip), hip.copy()
            for j in range(hip.shape[0]):
                if k0 + j >= 40:  # control step 41 on: simulation 1's third hip
                    hip[j, 1, 2] = bad
            return hip, knee

        monkeypatch.setattr(sim_mod.kernels, "available", lambda: False)
        monkeypatch.setattr(sim_mod, "leg_targets", poisoned)
    good, broken = simulate(SimConfig(seconds=1.0), [NAMED_MODES["walk"]] * 2, [0, 0], batched=batched)
    assert calls["k"] == 100  # the poisoned path is the one that ran
    assert good["failure"] == ""
    assert broken["failure"].startswith("non-finite control")
    assert broken["failure_time"] == pytest.approx(0.41)
    m = compute_metrics(broken, intended_lags=NAMED_MODES["walk"].intended_lags,
                        standing_height=broken["standing_height"], hip_height=broken["hip_height"], settle=0.2)
    assert not m.upright and "non-finite control" in m.fall_reason
    assert score(m).total == 0.0


def test_physics_knobs_change_the_model_and_validate():
    from cpg_mj.util.errors import ParameterError

    heavy = simulate(SimConfig(seconds=0.3, added_mass_kg=3.0), [NAMED_MODES["trot"]], [0])[0]
    assert heavy["mass"] == pytest.approx(15.0)
    for kw in (dict(friction=0), dict(friction=float("nan")), dict(added_mass_kg=-1)):
        with pytest.raises(ParameterError):
            SimConfig(**kw)
