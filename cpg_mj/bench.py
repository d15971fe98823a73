"""Benchmarks: how close the full pipeline gets to MuJoCo's own stepping.

``cpg-mj bench`` measures, on the same model and the same number of steps:

- the physics limit: :meth:`mujoco.batch.Batch.rollout` of the robot with precomputed
  controls (the standing posture), all threads;
- the full pipeline: :func:`cpg_mj.sim.simulate` as ``evaluate`` runs it (CPG network,
  leg mapping, physics, per-step checks, recording), batched;
- their ratio at 1, 8, 32 and 128 simulations;
- the CPG network alone, per network step, at batch 1 and 128;
- video: wall seconds per second of 640x480 video, simulation and encoding included.

Numbers are printed; nothing is asserted (tests do not time anything).
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


def _machine() -> dict:
    import mujoco

    return {"cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "mujoco": mujoco.__version__, "numpy": np.__version__, "processor": platform.processor() or ""}


def physics_limit(robot: str, nsim: int, control_steps: int, nthread: int = 0, repeat: int = 2) -> float:
    """Physics steps per second of ``Batch.rollout`` with precomputed controls (best of ``repeat``)."""
    import mujoco
    import mujoco.batch

    from .robots import get_robot
    from .sim import SimConfig

    spec = get_robot(robot)
    model = spec.load_model()
    sub = int(round(SimConfig().control_dt / model.opt.timestep))
    nstep = control_steps * sub
    ctrl = np.ascontiguousarray(np.broadcast_to(spec.neutral_ctrl(), (nsim, nstep, model.nu)))
    best = 0.0
    for _ in range(repeat):
        b = mujoco.batch.Batch(model, nsim, nthread=nthread)
        b.reset(keyframe=model.key(spec.home_key).id if spec.home_key else -1)
        t = time.perf_counter()
        b.rollout(nstep, ctrl, control_spec=int(mujoco.mjtState.mjSTATE_CTRL), record=("qpos",))
        best = max(best, nsim * nstep / (time.perf_counter() - t))
    return best


def pipeline(robot: str, nsim: int, control_steps: int, nthread: int = 0, repeat: int = 2) -> float:
    """Physics steps per second of the full pipeline (``simulate``, batched), best of ``repeat``."""
    from .modes import PAPER_MODES
    from .robots import get_robot
    from .sim import SimConfig, simulate

    model = get_robot(robot).load_model()
    cfg = SimConfig(robot=robot, seconds=control_steps / SimConfig().control_hz)
    sub = int(round(cfg.control_dt / model.opt.timestep))
    modes = [PAPER_MODES[i % len(PAPER_MODES)] for i in range(nsim)]
    best = 0.0
    for _ in range(repeat):
        t = time.perf_counter()
        simulate(cfg, modes, list(range(nsim)), nthread=nthread)
        best = max(best, nsim * control_steps * sub / (time.perf_counter() - t))
    return best


def cpg_cost_us(batch: int, steps: int = 2000) -> float:
    """Microseconds per network step (per network) of the CPG alone."""
    from .cpg import CPGNetwork
    from .modes import PAPER_MODES
    from .params import CPGParams

    net = CPGNetwork(CPGParams(), [PAPER_MODES[i % 8] for i in range(batch)])
    net.step(10)
    t = time.perf_counter()
    net.step(steps)
    return (time.perf_counter() - t) / steps / batch * 1e6


def video_cost(robot: str, seconds: float) -> float:
    """Wall seconds per second of 640x480 video: simulate one run, render and encode it."""
    from . import render
    from .modes import NAMED_MODES
    from .robots import get_robot
    from .sim import SimConfig, simulate

    problem = render.gl_problem()
    if problem:
        raise render.RenderUnavailable(problem)
    spec = get_robot(robot)
    t = time.perf_counter()
    rec = simulate(SimConfig(robot=robot, seconds=seconds), [NAMED_MODES["trot"]], [0])[0]
    cam = render.Camera(spec.load_model(), spec.camera)
    with tempfile.TemporaryDirectory() as d:
        render.write_video(cam, rec, Path(d) / "bench.mp4", "trot")
    cam.close()
    return (time.perf_counter() - t) / seconds


def run(robot: str = "quadruped", sizes=(1, 8, 32, 128), control_steps: int = 1000,
        video_seconds: float = 10.0, say=print) -> dict:
    """Measure everything; returns the numbers (also printed line by line through ``say``)."""
    out = {"robot": robot, "control_steps": control_steps, "machine": _machine(), "sizes": {}}
    for n in sizes:
        lim = physics_limit(robot, n, control_steps)
        pipe = pipeline(robot, n, control_steps)
        out["sizes"][str(n)] = {"limit_steps_per_s": lim, "pipeline_steps_per_s": pipe, "ratio": pipe / lim}
        say(f"{n:4d} sims: physics limit {lim:9.0f} steps/s, pipeline {pipe:9.0f} steps/s, ratio {pipe / lim:.2f}")
    eligible = {int(k): v for k, v in out["sizes"].items() if int(k) >= 32} or \
        {int(k): v for k, v in out["sizes"].items()}
    best_n = max(eligible, key=lambda k: eligible[k]["ratio"])
    out["best_batch"] = best_n
    out["pipeline_over_limit"] = eligible[best_n]["ratio"]
    out["limit_steps_per_s"] = eligible[best_n]["limit_steps_per_s"]
    out["pipeline_steps_per_s"] = eligible[best_n]["pipeline_steps_per_s"]
    out["cpg_us_per_network_step"] = {"1": cpg_cost_us(1), "128": cpg_cost_us(128)}
    say(f"CPG alone: {out['cpg_us_per_network_step']['1']:.1f} us per network step at batch 1, "
        f"{out['cpg_us_per_network_step']['128']:.2f} us at batch 128")
    try:
        out["video_wall_s_per_s"] = video_cost(robot, video_seconds)
        say(f"video: {out['video_wall_s_per_s']:.3f} wall s per s of 640x480 video (simulation + rendering + encoding)")
    except Exception as e:  # noqa: BLE001 - reported, not fatal
        out["video_wall_s_per_s"] = None
        out["video_error"] = " ".join(str(e).split())
        say(f"video: not measured ({out['video_error']})")
    say(f"best batch >= 32: {best_n} sims, pipeline / limit = {out['pipeline_over_limit']:.2f} (target >= 0.7); "
        f"video target <= 0.5 s per s")
    return out



def suite_wall_time(robot: str = "quadruped", seeds: int = 3, say=print) -> dict:
    """Wall time of the full evaluation suite on one robot, without video: the flat run
    (8 modes x seeds, 20 s), every scenario of :mod:`cpg_mj.scenarios` and the CoT-speed
    sweep, as ``cpg-mj evaluate --scenario all --no-video`` runs them (nothing written)."""
    from .config import EvalConfig
    from .evaluation import run_evaluation
    from .scenarios import SCENARIOS

    cfg = EvalConfig(seeds=seeds).replace(robot=robot)
    t = time.perf_counter()
    res = run_evaluation(cfg.replace(scenarios=list(SCENARIOS)), progress=False)
    total = time.perf_counter() - t
    parts = {name: d["wall_s"] for name, d in res.scenarios["scenarios"].items()}
    runs = sum(d["runs"] for d in res.scenarios["scenarios"].values())
    out = {"suite_wall_s": total, "suite_runs": runs, "suite_parts_s": parts, "cpus": os.cpu_count()}
    say(f"full suite ({robot}, {seeds} seeds, no video): {total:.1f} s wall for {runs} scenario runs + the speed "
        f"sweep on {os.cpu_count()} cores ({', '.join(f'{k} {v:.1f} s' for k, v in parts.items())}); target < 600 s")
    return out
