"""The main job: run all 8 modes on a robot, score them, select one, report.

``cpg-mj evaluate`` calls :func:`evaluate`. Data flows one way: constraints -> modes ->
batched simulation (every mode x seed in one :class:`mujoco.batch.Batch`) -> metrics
(:mod:`cpg_mj.metrics`) -> scores and selection (:mod:`cpg_mj.scoring`) -> the run folder
(:mod:`cpg_mj.report`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from .constraints import PAPER_CONSTRAINTS, enumerate_modes
from .errors import ParameterError
from .metrics import DEFAULT_SETTLE_S, compute_metrics
from .modes import TransitionMatrix
from .scoring import TERMS, Weights, aggregate, pareto_front, select
from .sim import SimConfig, simulate


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Settings of an evaluation.

    Attributes:
        sim: physics run settings (robot, seconds, frequency, mapping, CPG parameters).
        seeds: number of seeds per mode (seeds 0 .. seeds - 1).
        weights: score weights.
        settle_s: metrics ignore the first ``settle_s`` seconds (ramp-in and settling).
        video: render a video per mode and the contact sheet.
        nthread: batch threads (0: all cores).
    """

    sim: SimConfig = SimConfig()
    seeds: int = 3
    weights: Weights = Weights()
    settle_s: float = DEFAULT_SETTLE_S
    video: bool = True
    nthread: int = 0

    def __post_init__(self):
        if self.sim.mapping is None:  # record the mapping actually used
            from .robots import get_robot

            object.__setattr__(self, "sim", dataclasses.replace(self.sim, mapping=get_robot(self.sim.robot).mapping))
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ParameterError(f"seeds must be an integer >= 1, got {self.seeds!r}")
        if not (isinstance(self.settle_s, (int, float)) and math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ParameterError(f"settle_s must be a finite number >= 0, got {self.settle_s!r}")
        if self.sim.seconds - self.settle_s < 1.0:
            raise ParameterError(
                f"seconds ({self.sim.seconds:g}) must exceed the settle time ({self.settle_s:g} s) by at least 1 s"
            )


@dataclasses.dataclass
class EvalResult:
    """What an evaluation produced (also written to the run folder)."""

    modes: list[TransitionMatrix]
    recordings: dict[tuple[str, int], dict]
    metrics: dict[tuple[str, int], object]
    summaries: tuple
    pareto: tuple[str, ...]
    selection: object
    rows: list[dict]
    wall_s: dict[str, float]


class Progress:
    """A one-line progress bar on stderr (plain lines when stderr is not a terminal)."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled = label, enabled
        self.t0 = time.time()
        self.tty = sys.stderr.isatty()
        self.last = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * done / max(total, 1))
        step = 1 if self.tty else 10
        if pct // step == self.last and done != total:
            return
        self.last = pct // step
        el = time.time() - self.t0
        eta = el / done * (total - done) if done else 0.0
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        line = f"{self.label} [{bar}] {pct:3d}%  {el:5.1f} s elapsed, {eta:5.1f} s left"
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done == total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def mode_row(mode: TransitionMatrix, summary, weights: Weights) -> dict:
    """The flat per-mode row of ``scores.json`` / ``scores.csv``."""
    mean, std = summary.mean, summary.std
    row = {
        "name": mode.name,
        "c": list(mode.flat),
        "upright": bool(summary.upright),
        "n_upright": summary.n_upright,
        "fell_at": summary.fell_at,
        "fall_reasons": list(summary.fall_reasons),
        "forward_speed_mps": mean["forward_speed_mps"],
        "cost_of_transport": mean["cot"],
        "work_j": mean["work_j"],
        "mean_power_w": mean["mean_power_w"],
        "roll_rms_deg": mean["roll_rms_deg"],
        "pitch_rms_deg": mean["pitch_rms_deg"],
        "min_torso_up": mean["min_torso_up"],
        "height_std_m": mean["height_std_m"],
        "lateral_drift_m": mean["lateral_drift_m"],
        "heading_change_deg": mean["heading_change_deg"],
        "froude": mean["froude"],
        "phase_error_cycles": mean["phase_error_cycles"],
        "phase_lags": list(mean["phase_lags"]),
        "gait_period_s": mean["gait_period_s"],
        "duty_factor": list(mean["duty_factor"]),
    }
    for k in TERMS:
        row[k] = summary.score_mean[k]
    row["score"] = summary.score_mean["total"]
    row["score_std"] = summary.score_std["total"]
    row["spread"] = {
        "forward_speed_mps": std["forward_speed_mps"],
        "cost_of_transport": std["cot"],
        "work_j": std["work_j"],
        "roll_rms_deg": std["roll_rms_deg"],
        "pitch_rms_deg": std["pitch_rms_deg"],
        "phase_error_cycles": std["phase_error_cycles"],
        **{k: summary.score_std[k] for k in TERMS},
    }
    row["weights"] = weights.as_dict()
    return row


def run_evaluation(cfg: EvalConfig, progress: bool = True) -> EvalResult:
    """Simulate, measure and score every constraint-satisfying mode (no files written)."""
    modes = enumerate_modes(4, PAPER_CONSTRAINTS)
    seeds = list(range(cfg.seeds))
    pairs = [(m, s) for m in modes for s in seeds]
    t0 = time.time()
    bar = Progress(f"simulating {len(modes)} modes x {len(seeds)} seeds ({cfg.sim.seconds:g} s each)", progress)
    recs = simulate(cfg.sim, [m for m, _ in pairs], [s for _, s in pairs], nthread=cfg.nthread, progress=bar)
    t_sim = time.time() - t0
    recordings, metrics = {}, {}
    for (m, s), rec in zip(pairs, recs):
        recordings[(m.name, s)] = rec
        metrics[(m.name, s)] = compute_metrics(
            rec, intended_lags=m.intended_lags, standing_height=rec["standing_height"],
            hip_height=rec["hip_height"], settle=cfg.settle_s,
        )
    summaries = aggregate({m.name: [metrics[(m.name, s)] for s in seeds] for m in modes}, cfg.weights)
    front = pareto_front(summaries)
    sel = select(summaries, cfg.weights)
    by_name = {m.name: m for m in modes}
    rows = [mode_row(by_name[s.mode], s, cfg.weights) for s in summaries]
    order = {name: i for i, (name, _) in enumerate(sel.ranking)}
    rows.sort(key=lambda r: order[r["name"]])
    return EvalResult(modes, recordings, metrics, summaries, front, sel, rows,
                      {"simulate": t_sim, "metrics": time.time() - t0 - t_sim})


def evaluate(cfg: EvalConfig, out_dir: str | Path | None = None, progress: bool = True,
             jobs: int | None = None) -> tuple[EvalResult, Path]:
    """Run the evaluation and write the run folder; returns the result and the folder.

    ``jobs`` video worker processes (default: one per core) render and encode the videos;
    the files are the same whatever their number.

    The folder is checked first but created only once the simulations succeeded, so a run
    refused or failed before then leaves nothing behind.
    """
    from . import io, report

    out_dir = report.default_run_dir(cfg) if out_dir is None else Path(out_dir)
    io.check_dir_creatable(out_dir)
    res = run_evaluation(cfg, progress)
    out = report.prepare_run_dir(out_dir, cfg)
    report.write_run(out, cfg, res, progress=progress, jobs=jobs)
    return res, out
