"""The CPG drives MuJoCo quadrupeds: upright, walking and phase-faithful in all 8 modes."""

import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.metrics.physics import FallRule
from cpg_mj.network import phase
from cpg_mj.network.modes import NAMED_MODES, PAPER_MODES
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.robots.registry import get_robot
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.util.errors import ParameterError

SEEDS = (0, 1, 2)
SECONDS = 20.0
NAMES = [m.name for m in PAPER_MODES]
RULE = FallRule()


def _run_all(robot):
    cfg = SimConfig(robot=robot, seconds=SECONDS)
    modes = [m for m in PAPER_MODES for _ in SEEDS]
    seeds = [s for _ in PAPER_MODES for s in SEEDS]
    recs = simulate(cfg, modes, seeds)
    return {(m.name, s): r for m, s, r in zip(modes, seeds, recs)}


@pytest.fixture(scope="module")
def ours():
    return _run_all("quadruped")


@pytest.fixture(scope="module")
def dmc():
    return _run_all("dmc-quadruped")


def _assert_upright(rec, robot):
    spec = get_robot(robot)
    assert rec["failure"] == "", rec["failure"]
    for k in ("torso_pos", "torso_quat", "hip_angle", "power"):
        assert np.all(np.isfinite(rec[k])), k
    assert np.all(np.diff(rec["t"]) > 0)
    up = rec["torso_up"]
    z = rec["torso_pos"][:, 2]
    assert up.min() >= RULE.min_up, f"torso_up fell to {up.min():.3f} at t = {rec['t'][up.argmin()]:.2f} s"
    low = RULE.min_height_ratio * spec.standing_height
    assert z.min() >= low, f"torso height fell to {z.min():.3f} m (< {low:.3f})"
    assert not RULE.fallen(up, z, spec.standing_height).any()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mode", NAMES)
def test_our_robot_upright_and_advancing(ours, mode, seed):
    rec = ours[(mode, seed)]
    _assert_upright(rec, "quadruped")
    assert rec["torso_pos"][-1, 0] - rec["torso_pos"][0, 0] > 0


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mode", ["walk", "trot"])
def test_walk_and_trot_reach_0p1_mps(ours, mode, seed):
    rec = ours[(mode, seed)]
    speed = (rec["torso_pos"][-1, 0] - rec["torso_pos"][0, 0]) / SECONDS
    assert speed >= 0.1, speed


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mode", NAMES)
def test_dmc_quadruped_upright(dmc, mode, seed):
    _assert_upright(dmc[(mode, seed)], "dmc-quadruped")


@pytest.mark.parametrize("mode", NAMES)
def test_gait_survives_the_physics(ours, mode):
    """Hip angles measured in MuJoCo keep the mode's phases and the commanded period."""
    m = NAMED_MODES[mode]
    for seed in SEEDS:
        rec = ours[(mode, seed)]
        dt = rec["t"][1] - rec["t"][0]
        tail = rec["t"] >= 5.0
        hips = rec["hip_angle"][tail]
        r = phase.measure(hips - hips.mean(axis=0), dt)
        err = r.errors(m.intended_lags)
        assert np.all(err <= 0.1), (seed, err)
        assert np.allclose(r.periods, 1 / SimConfig.frequency_hz, rtol=0.05), r.periods


def test_feet_alternate_contact(ours):
    """A real gait: every foot both touches down and lifts off, every mode."""
    for (mode, seed), rec in ours.items():
        c = rec["foot_contact"][rec["t"] >= 5.0]
        frac = c.mean(axis=0)
        assert np.all(frac > 0.2) and np.all(frac < 0.99), (mode, seed, frac)


def test_fig6_schedule_in_physics_stays_upright():
    cfg = SimConfig(seconds=30.0)
    sched = parse_schedule("0:bound,1500:mode4,2000:trot")
    rec = simulate(cfg, [sched], [0])[0]
    _assert_upright(rec, "quadruped")
    assert list(np.unique(rec["mode_index"])) == [0, 1, 2]
    assert rec["mode_index"][1499] == 0 and rec["mode_index"][1500] == 1 and rec["mode_index"][2000] == 2


def test_single_and_batched_runs_are_identical():
    cfg = SimConfig(seconds=3.0)
    scheds = [Schedule.constant(NAMED_MODES["walk"]), parse_schedule("0:trot,150:gallop")]
    a = simulate(cfg, scheds, [3, 4], batched=True)
    b = simulate(cfg, scheds, [3, 4], batched=False)
    c = simulate(cfg, scheds, [3, 4], batched=True, nthread=1)
    for ra, rb, rc in zip(a, b, c):
        for k, v in ra.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, rb[k]), k
                assert np.array_equal(v, rc[k]), k


def test_same_seed_same_numbers_other_seed_differs():
    cfg = SimConfig(seconds=2.0)
    a, b, c = simulate(cfg, [NAMED_MODES["walk"]] * 3, [7, 7, 8])
    assert np.array_equal(a["torso_pos"], b["torso_pos"])
    assert not np.array_equal(a["torso_pos"], c["torso_pos"])


def test_run_starts_from_standing_without_a_jolt():
    cfg = SimConfig(seconds=1.0)
    rec = simulate(cfg, [NAMED_MODES["bound"]], [0])[0]
    spec = get_robot("quadruped")
    # first 0.1 s: the ramp has barely begun; the body stays at standing height and level
    first = rec["t"] <= 0.1
    assert np.all(np.abs(rec["torso_pos"][first, 2] - spec.standing_height) < 0.02)
    assert np.all(rec["torso_up"][first] > 0.99)
    assert np.max(np.abs(rec["hip_angle"][first])) < 0.05


def test_divergence_is_recorded_not_hidden():
    """A diverging physics state (huge joint velocity) is reported, never silently reset."""
    cfg = SimConfig(seconds=1.0)
    from cpg_mj.sim import simulation as sim_mod

    orig = sim_mod.plan_runs

    def sabotaged(*a, **k):
        p = orig(*a, **k)
        p.qvel0[1, 6:] = 1e12
        return p

    sim_mod.plan_runs = sabotaged
    try:
        for batched in (True, False):
            good, bad = simulate(cfg, [NAMED_MODES["walk"]] * 2, [0, 0], batched=batched)
            assert good["failure"] == ""
            assert bad["failure"] != "" and np.isfinite(bad["failure_time"])
            assert "warning" in bad["failure"].lower() or "non-finite" in bad["failure"]
            # frozen after the failure, power 0: nothing after it looks like a live result
            after = bad["t"] >= bad["failure_time"]
            assert np.all(bad["power"][after] == 0.0)
            assert np.all(bad["torso_pos"][after] == bad["torso_pos"][after][0])
    finally:
        sim_mod.plan_runs = orig


def test_mass_and_contract_arrays():
    rec = simulate(SimConfig(seconds=0.5), [NAMED_MODES["trot"]], [0])[0]
    T = 50
    assert rec["t"].shape == (T,)
    assert rec["torso_pos"].shape == (T, 3) and rec["torso_up"].shape == (T,)
    assert rec["hip_angle"].shape == (T, 4) and rec["foot_contact"].shape == (T, 4)
    assert rec["foot_contact"].dtype == bool and rec["power"].shape == (T,)
    model = get_robot("quadruped").load_model()
    assert rec["mass"] == pytest.approx(float(np.sum(model.body_mass)))
    assert 10 <= rec["mass"] <= 15


@pytest.mark.parametrize(
    "kw",
    [dict(seconds=0), dict(seconds=-1), dict(seconds=float("nan")), dict(frequency_hz=0),
     dict(control_hz=-5), dict(ramp_s=-1)],
)
def test_bad_config(kw):
    with pytest.raises(ParameterError):
        SimConfig(**kw)


def test_control_period_must_fit_the_timestep():
    with pytest.raises(ParameterError, match="timestep"):
        simulate(SimConfig(seconds=1.0, control_hz=333.0), [NAMED_MODES["walk"]], [0])


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "cpg_mj", *args], capture_output=True, text=True, timeout=300)


def test_simulate_cli_writes_the_contract(tmp_path):
    out = tmp_path / "run.npz"
    res = _cli("simulate", "--robot", "quadruped", "--mode", "walk", "--seconds", "2", "--seed", "1", "--out", str(out))
    assert res.returncode == 0, res.stderr
    d = np.load(out)
    for k in ("t", "torso_pos", "torso_up", "hip_angle", "foot_contact", "power", "mass"):
        assert k in d.files, k
    assert d["torso_pos"].shape == (200, 3) and d["mass"].shape == ()


@pytest.mark.parametrize(
    "args",
    [
        ["--robot", "nope", "--mode", "walk"],
        ["--mode", "wlak"],
        ["--mode", "[1,0,2,0,0,1,0,-1]"],
        ["--schedule", "0:walk,999999:trot"],
        ["--mode", "walk", "--seconds", "0"],
        ["--mode", "walk", "--seconds", "-3"],
        ["--mode", "walk", "--seconds", "nan"],
        ["--mode", "walk", "--seed", "-1"],
        ["--mode", "walk", "--frequency", "0"],
        ["--mode", "walk", "--schedule", "0:trot"],
        [],
    ],
)
def test_simulate_bad_input(tmp_path, args, forked_cli):
    out = tmp_path / "run.npz"
    res = forked_cli.run("simulate", *args, "--out", str(out))  # a process per case, forked (see conftest.py)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not out.exists()


def test_simulate_unwritable_output(tmp_path, forked_cli):
    res = forked_cli.run("simulate", "--mode", "walk", "--seconds", "1", "--out", str(tmp_path / "missing" / "r.npz"))
    assert res.returncode == 2 and "cannot write" in res.stderr


def test_a_hip_radius_cap_above_the_limit_cycle_changes_only_a_relock():
    """Capped above the largest radius of the limit cycle and of a seeded start, locked gaits
    run the same bit for bit and a switch's relock does not (its CPGs swell above the
    cycle); capped at 1 the cap clips the cycle itself."""
    scheds = [Schedule.constant(NAMED_MODES["trot"]), Schedule.constant(NAMED_MODES["mode3"]),
              parse_schedule("0:mode3,150:trot")]
    free = simulate(SimConfig(seconds=3.0), scheds, [0, 0, 0])
    held = simulate(SimConfig(seconds=3.0, hip_radius_cap=1.1), scheds, [0, 0, 0])
    clipped = simulate(SimConfig(seconds=3.0, hip_radius_cap=1.0), scheds[:1], [0])
    for a, b in zip(free[:2], held[:2]):
        assert np.array_equal(a["ctrl"], b["ctrl"]) and np.array_equal(a["qpos"], b["qpos"])
    assert np.array_equal(free[2]["ctrl"][:150], held[2]["ctrl"][:150])
    assert not np.array_equal(free[2]["ctrl"][150:], held[2]["ctrl"][150:])
    assert not np.array_equal(free[0]["ctrl"], clipped[0]["ctrl"])


def test_a_run_is_the_same_whatever_the_length_of_its_physics_calls(monkeypatch):
    """The chunk a physics call runs (``CHUNK_STEPS``) and the pieces a run is advanced in
    change how MuJoCo is called, never the recording: bit for bit, a kick and a switch
    inside a chunk included."""
    from cpg_mj.sim import simulation as sim_mod
    from cpg_mj.sim.simulation import Simulation

    cfg = SimConfig(seconds=3.0)
    scheds = [Schedule.constant(NAMED_MODES["trot"]), parse_schedule("0:mode3,137:trot")]

    def run(chunk, pieces=()):
        monkeypatch.setattr(sim_mod, "CHUNK_STEPS", chunk)
        S = Simulation(cfg, scheds, [0, 1], kicks=[[(61, (0.3, 0.0, 0.0))]] * 2)
        for k in pieces:
            S.run(until=k)
        S.run()
        return S.recordings()

    ref = run(sim_mod.CHUNK_STEPS)
    for chunk, pieces in ((25, ()), (7, ()), (100, (1, 99, 160, 161)), (300, (250,))):
        for a, b in zip(ref, run(chunk, pieces)):
            for key in ("ctrl", "qpos", "power", "cpg_x", "foot_force"):
                assert np.array_equal(a[key], b[key]), (chunk, pieces, key)
            assert a["failure"] == b["failure"]


def test_the_next_chunks_controls_are_computed_while_this_chunk_is_checked_not_while_mujoco_steps(monkeypatch):
    """In a run of several chunks, a chunk's controls (after the first) start once MuJoCo's
    call of the chunk before has returned, and are done before that chunk's progress
    report: never beside MuJoCo's threads, never left running past a report."""
    from cpg_mj.sim import simulation as sim_mod
    from cpg_mj.sim.backends import BatchBackend
    from cpg_mj.sim.simulation import Simulation

    events, real_run, real_controls = [], BatchBackend.run, Simulation._controls

    def run(self, ids, ctrl):
        events.append("physics")
        out = real_run(self, ids, ctrl)
        events.append("physics done")
        return out

    def controls(self, k0, *a):
        events.append(f"controls {k0}")
        out = real_controls(self, k0, *a)
        events.append(f"controls {k0} done")
        return out

    monkeypatch.setattr(BatchBackend, "run", run)
    monkeypatch.setattr(Simulation, "_controls", controls)
    monkeypatch.setattr(sim_mod, "CHUNK_STEPS", 40)
    S = Simulation(SimConfig(seconds=1.2), [Schedule.constant(NAMED_MODES["trot"])] * 2, [0, 1])
    S.run(progress=lambda k, total: events.append(f"report {k}"))
    assert events == ["controls 0", "controls 0 done"] + [
        e for k in (0, 40, 80) for e in ["physics", "physics done"] + (
            [f"controls {k + 40}", f"controls {k + 40} done"] if k < 80 else []) + [f"report {k + 40}"]]
