"""``cpg-mj bench --scale``: the scenario suite and transitions on 1 and on 2 workers.

Each study runs twice, on a local Dask cluster of one single-thread worker process and on
one of two (every task's batch on one thread, so that a worker is one core), side by side in one run (the flat evaluation the suite needs runs once,
here). Per study: the wall time on each cluster (from the first task submitted to the
last result), the speed-up, the number of tasks, the share of the time the workers were
busy in tasks (``busy = task seconds / (workers x wall)``), and whether both clusters gave
the same results (the suite's thresholds; every transitions run's measures).
"""

from __future__ import annotations

import json
import time

from cpg_mj.scale.cluster import task_mapper
from cpg_mj.selection.config import SCENARIOS, EvalConfig, resolve_modes
from cpg_mj.selection.evaluation import evaluate_modes
from cpg_mj.sim.config import SimConfig
from cpg_mj.studies.scenarios import run_suite
from cpg_mj.studies.transitions import run_transitions
from cpg_mj.studies.transitions_config import TransitionsConfig

WORKERS = (1, 2)
TRANSITION_BATCH = 48
"""Runs per transitions task here: small enough that two workers share the work evenly."""


def _plain_runs(res) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("_")} for r in res.runs]


def same(a, b) -> bool:
    """Equal to the last bit, NaN equal to NaN (a threshold nothing held is NaN): the two
    as JSON text, whose floats are written exactly (shortest round-trip repr)."""
    def text(x):
        return json.dumps(x, sort_keys=True, default=repr)
    return text(a) == text(b)


def _on_clusters(run, same, say, label: str) -> dict:
    """``run(map_tasks)`` on each cluster of :data:`WORKERS`; the measures of the module docstring."""
    walls, out = {}, {}
    results = []
    for n in WORKERS:
        with task_mapper(None, n, nthread=1) as mapper:  # single-thread workers: a worker is a core
            t0 = time.perf_counter()
            results.append(run(mapper))
            wall = time.perf_counter() - t0
        walls[n] = wall
        out[f"workers_{n}"] = {"wall_s": wall, "tasks": mapper.tasks, "busy": mapper.busy_s / (n * wall)}
        say(f"{label}: {n} worker{'s' if n > 1 else ''}: {wall:.1f} s, {mapper.tasks} tasks, "
            f"busy {out[f'workers_{n}']['busy']:.0%}")
    out["speedup"] = walls[WORKERS[0]] / walls[WORKERS[-1]]
    out["tasks"] = out[f"workers_{WORKERS[-1]}"]["tasks"]
    out["busy"] = out[f"workers_{WORKERS[-1]}"]["busy"]
    out["same_results"] = bool(same(results[0], results[-1]))
    say(f"{label}: speed-up {out['speedup']:.2f}x with {WORKERS[-1]} workers over {WORKERS[0]}; same results: "
        f"{out['same_results']}")
    return out


def scale(robot, modes=None, seeds: int = 3, say=print) -> dict:
    """The scaling measures of the suite and of transitions (see the module docstring).

    Args:
        robot: the robot (name, description file or RobotSpec).
        modes: the modes of both studies (default: the paper's 8).
        seeds: the suite's flat-evaluation seeds.
    """
    modes = resolve_modes(modes)
    cfg = EvalConfig(sim=SimConfig(robot=robot), modes=modes, seeds=seeds)
    t0 = time.perf_counter()
    flat = evaluate_modes(cfg, progress=False)
    say(f"flat evaluation for the suite: {time.perf_counter() - t0:.1f} s (here)")
    names = [s for s in SCENARIOS if s != "flat"]
    suite = _on_clusters(lambda m: run_suite(flat, names, map_tasks=m), lambda a, b: all(
        same(a["scenarios"][n]["thresholds"], b["scenarios"][n]["thresholds"]) for n in names), say, "suite")
    tc = TransitionsConfig(sim=cfg.sim, modes=modes, batch=TRANSITION_BATCH)
    trans = _on_clusters(lambda m: run_transitions(tc, map_tasks=m),
                         lambda a, b: same(_plain_runs(a), _plain_runs(b)), say, "transitions")
    return {"scale": {"suite": suite, "transitions": trans, "modes": [m.name for m in modes],
                      "robot": cfg.sim.robot_name, "workers": list(WORKERS),
                      "transitions_runs": tc.n_runs, "transition_batch": TRANSITION_BATCH}}

