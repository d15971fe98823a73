"""The whole evaluation: every mode on flat ground, then the scenario suite and the speed
range the configuration asks for (``scenarios``; ``all`` also sweeps the speed range)."""

from __future__ import annotations

import sys
import time

from cpg_mj.robots.registry import get_robot
from cpg_mj.selection.config import SCENARIOS, EvalConfig
from cpg_mj.selection.evaluation import Results, evaluate_modes
from cpg_mj.sim.memory import check_recording_memory
from cpg_mj.studies.scenarios import run_suite
from cpg_mj.studies.speedrange import speed_range


def run_evaluation(cfg: EvalConfig, progress: bool = True, nthread: int = 0, map_tasks=None) -> Results:
    """Simulate, measure and score every mode of ``cfg`` (no files written), then run the
    scenarios of ``cfg.scenarios`` on the same modes and seeds.

    All modes x seeds run in one :class:`mujoco.batch.Batch` (``nthread`` threads, 0 for
    all cores; the numbers do not depend on it). ``map_tasks`` runs the scenario suite as
    one task per scenario and mode (:func:`cpg_mj.studies.scenarios.run_suite`).
    """
    check_recording_memory(len(cfg.modes) * cfg.seeds, cfg.sim.steps, get_robot(cfg.sim.robot).load_model())
    res = evaluate_modes(cfg, progress=progress, nthread=nthread)
    if not cfg.scenarios:
        return res
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if progress else None
    w = {n: 1.0 for n in cfg.scenarios} | dict(cfg.scenario_weights)
    res.scenarios = run_suite(res, cfg.scenarios, nthread=nthread, weights=w, say=say,
                              recordings=res.scenario_recordings, map_tasks=map_tasks)
    if set(cfg.scenarios) == set(SCENARIOS):  # "all" also sweeps the speed range
        t1 = time.time()
        res.speed = speed_range(cfg.replace(scenarios=[]), nthread=nthread)
        if say:
            say(f"speed range: {time.time() - t1:.1f} s")
    return res
