"""The main job: run the modes on a robot, score them, select one.

:func:`run_evaluation` is the work behind ``cpg-mj evaluate`` and
:func:`cpg_mj.evaluate`; it writes nothing (:func:`cpg_mj.studies.report.write_run` writes the
run folder). Data flows one way: configuration (:mod:`cpg_mj.selection.config`: the modes the
constraints admit) -> batched simulation (every mode x seed in one
:class:`mujoco.batch.Batch`) -> metrics (:mod:`cpg_mj.metrics.measures`) -> scores and selection
(:mod:`cpg_mj.selection.scoring`) -> :class:`Results`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
from tqdm import tqdm

from cpg_mj.metrics.confidence import Decision, decide, row_intervals
from cpg_mj.metrics.footfalls import circ_mean
from cpg_mj.metrics.measures import Metrics, compute_metrics
from cpg_mj.metrics.slip import run_slip_ratio
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.selection.config import EvalConfig
from cpg_mj.selection.scoring import ModeSummary, Selection, Weights, aggregate, pareto_front, select
from cpg_mj.selection.terms import TERMS
from cpg_mj.sim.recording import Recording
from cpg_mj.sim.simulation import simulate
from cpg_mj.util.errors import ParameterError

__all__ = ["EvalConfig", "Results", "evaluate_modes", "mode_row"]


@dataclasses.dataclass
class Results:
    """What an evaluation produced; :func:`cpg_mj.write_run` writes it as a run folder.

    Attributes:
        config: the configuration evaluated.
        modes: the modes evaluated, in the configuration's order.
        table: one row per mode, ranked best first, with the same keys as the ``modes``
            list of ``scores.json`` (``pandas.DataFrame(results.table)`` works). Floats
            are Python floats (``inf`` where ``scores.json`` writes ``"inf"``).
        selected: the name of the selected mode, or ``None`` when no mode stayed upright
            in every seed (nothing that fell is selected).
        selection: the full :class:`~cpg_mj.selection.scoring.Selection` (ranking, margin, why).
        pareto: the modes on the Pareto front of (speed up, CoT down, stability up).
        recordings: ``recordings[mode][seed]``, a :class:`~cpg_mj.sim.recording.Recording`.
        metrics: ``metrics[mode][seed]``, a :class:`~cpg_mj.metrics.measures.Metrics`.
        summaries: per-mode :class:`~cpg_mj.selection.scoring.ModeSummary` over seeds.
        timing: wall seconds per stage (``simulate``, ``metrics``).
        decision: the :class:`~cpg_mj.metrics.confidence.Decision`: whether ``selected`` beats
            every other mode beyond the 95% interval of the paired difference of totals.
        scenarios: the scenario suite (:func:`cpg_mj.studies.scenarios.run_suite`), or None
            (filled by :func:`cpg_mj.studies.evaluate.run_evaluation`).
        speed: the CoT-speed curves (:func:`cpg_mj.studies.speedrange.speed_range`), or None.
        scenario_recordings: per scenario, ``{(mode, key, "held" | "failed"): Recording}``:
            the run of the hardest level that held and of the easiest that failed.
        tie: the modes that cannot be told apart from the best-ranked one (itself first;
            just ``(selected,)`` when the selection is decided). ``selected`` stays the
            best-ranked mode either way; a tie is reported by ``tie`` / ``decision``.
    """

    config: EvalConfig
    modes: tuple[TransitionMatrix, ...]
    table: list[dict]
    selected: str | None
    selection: Selection
    pareto: tuple[str, ...]
    recordings: dict[str, dict[int, Recording]]
    metrics: dict[str, dict[int, Metrics]]
    summaries: tuple[ModeSummary, ...]
    timing: dict[str, float]
    decision: Decision | None = None
    tie: tuple[str, ...] = ()
    scenarios: dict | None = None
    speed: dict | None = None
    scenario_recordings: dict = dataclasses.field(default_factory=dict)

    @property
    def rows(self) -> list[dict]:
        """Alias of :attr:`table`."""
        return self.table


class Progress:
    """A tqdm progress bar on stderr, fed as ``progress(done, total)``.

    Shown on a terminal; when stderr is not a terminal (a log, CI) it prints nothing, so
    logs hold results rather than carriage returns.
    """

    def __init__(self, label: str, enabled: bool = True, unit: str = "step"):
        self.label, self.unit = label, unit
        self.enabled = enabled and sys.stderr.isatty()
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.label, unit=self.unit, file=sys.stderr, leave=True)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _majority(values):
    """The most common value (the first seen among equals)."""
    values = list(values)
    return max(dict.fromkeys(values), key=values.count) if values else None


def _circular(runs, field: str) -> list[float]:
    """Per-leg circular mean over seeds of a tuple of phases (NaN if a seed's is NaN)."""
    cols = zip(*(getattr(m, field) for m in runs))
    return [circ_mean(c) if all(math.isfinite(x) for x in c) else math.nan for c in cols]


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
        "phase_lags": _circular(summary.runs, "phase_lags"),
        "gait_period_s": mean["gait_period_s"],
        "duty_factor": list(mean["duty_factor"]),
        "positive_work_j": mean["positive_work_j"],
        "electrical_energy_j": mean["electrical_energy_j"],
        "cot_positive": mean["cot_positive"],
        "cot_electrical": mean["cot_electrical"],
        # phases: circular means over seeds (0.99 and 0.01 average to 0, not 0.5)
        "touchdown_lags": _circular(summary.runs, "touchdown_lags"),
        "touchdown_lag_errors": list(mean["touchdown_lag_errors"]),
        "touchdowns_per_cycle": list(mean["touchdowns_per_cycle"]),
        "footfall_error_cycles": mean["footfall_error_cycles"],
        "hind_duty_factor": mean["hind_duty_factor"],
        "limb_phase": (circ_mean([m.limb_phase for m in summary.runs])
                       if all(math.isfinite(m.limb_phase) for m in summary.runs) else math.nan),
        "gait_class": _majority([m.gait_class for m in summary.runs]),
        "walking": _majority([bool(m.walking) for m in summary.runs]),
        "slip_ratio": mean["slip_ratio"],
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
    fields = {"forward_speed_mps": "forward_speed_mps", "cost_of_transport": "cot", "work_j": "work_j",
              "positive_work_j": "positive_work_j", "electrical_energy_j": "electrical_energy_j",
              "cot_positive": "cot_positive", "cot_electrical": "cot_electrical", "roll_rms_deg": "roll_rms_deg",
              "pitch_rms_deg": "pitch_rms_deg", "min_torso_up": "min_torso_up",
              "phase_error_cycles": "phase_error_cycles", "footfall_error_cycles": "footfall_error_cycles",
              "hind_duty_factor": "hind_duty_factor", "slip_ratio": "slip_ratio", **{k: k for k in TERMS},
              "score": "score"}
    hw = row_intervals(summary, list(fields.values()))
    row["ci95"] = {k: hw[f] for k, f in fields.items()}
    row["weights"] = weights.as_dict()
    failures = [r for r in summary.fall_reasons if is_simulation_failure(r)]
    row["failed"] = bool(failures)  # the simulation broke (diverged), not the robot falling
    row["failure"] = failures[0] if failures else ""
    return row


FAILURE_REASONS = ("CPG network diverged", "non-finite", "MuJoCo warning", "simulation time did not advance")
"""How the reasons of :mod:`cpg_mj.sim.simulation`'s failure checks (and non-finite data) begin."""


SATURATION_WARNING = 0.05
"""Share of the run with hip targets at their actuator's limit above which evaluate warns."""


def command_saturation(rec, layout) -> float:
    """Share of (sample, leg) pairs whose hip target sits at its actuator's ctrl limit.

    The leg mapping's targets are clipped to ``ctrlrange``; a target pinned at a limit is
    a command the robot never received, so the mode ran with a flattened signal.
    """
    hip = np.asarray(rec["ctrl"])[:, layout.hip_ids]
    lo, hi = layout.lo[layout.hip_ids], layout.hi[layout.hip_ids]
    tol = 1e-6 * np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    return float(np.mean((hip <= lo + tol) | (hip >= hi - tol))) if hip.size else 0.0


def is_simulation_failure(reason: str) -> bool:
    """Whether a fall reason is a simulation failure (divergence), not a fall."""
    return isinstance(reason, str) and reason.startswith(FAILURE_REASONS)


def nothing_selectable(rows) -> bool:
    """True when no mode stayed upright in every seed: nothing can be selected."""
    return not any(r["upright"] for r in rows)


def evaluate_modes(cfg: EvalConfig, progress: bool = True, nthread: int = 0) -> Results:
    """Simulate, measure and score every mode of ``cfg`` on flat ground (no files written).

    The scenario suite of ``cfg.scenarios`` is run on top of this by
    :func:`cpg_mj.studies.evaluate.run_evaluation`.

    All modes x seeds run in one :class:`mujoco.batch.Batch` (``nthread`` threads, 0 for
    all cores; the numbers do not depend on it).
    """
    if not isinstance(cfg, EvalConfig):
        raise ParameterError(f"the evaluation needs an EvalConfig, got {type(cfg).__name__}")
    modes = cfg.modes
    seeds = cfg.seed_list
    pairs = [(m, s) for m in modes for s in seeds]
    t0 = time.time()
    bar = Progress(f"simulating {len(modes)} modes x {len(seeds)} seeds ({cfg.sim.seconds:g} s each)", progress)
    recs = simulate(cfg.sim, [m for m, _ in pairs], [s for _, s in pairs], nthread=nthread, progress=bar)
    bar.close()
    t_sim = time.time() - t0
    robot = cfg.sim.robot
    motor = robot.motor
    kinematics = robot.load_model()  # forward kinematics of the recorded qpos, for the foot slip
    recordings: dict[str, dict[int, Recording]] = {m.name: {} for m in modes}
    metrics: dict[str, dict[int, Metrics]] = {m.name: {} for m in modes}
    for (m, s), rec in zip(pairs, recs):
        recordings[m.name][s] = rec
        met = compute_metrics(
            rec, intended_lags=m.intended_lags, standing_height=rec.standing_height,
            hip_height=rec.hip_height, settle=cfg.settle_s, motor=motor,
        )
        metrics[m.name][s] = dataclasses.replace(met, slip_ratio=run_slip_ratio(kinematics, robot, rec, cfg.settle_s))
    summaries = aggregate({m.name: [metrics[m.name][s] for s in seeds] for m in modes}, cfg.weights)
    front = pareto_front(summaries)
    sel = select(summaries, cfg.weights)
    decision = decide(summaries, [n for n, _ in sel.ranking])
    sel = dataclasses.replace(sel, why=f"{sel.why}; {decision.text()}")
    by_name = {m.name: m for m in modes}
    rows = [mode_row(by_name[s.mode], s, cfg.weights) for s in summaries]
    layout = cfg.sim.robot.layout
    for r in rows:
        r["hip_saturation"] = float(np.mean([command_saturation(recordings[r["name"]][s], layout) for s in seeds]))
    order = {name: i for i, (name, _) in enumerate(sel.ranking)}
    rows.sort(key=lambda r: order[r["name"]])
    res = Results(
        config=cfg, modes=tuple(modes), table=rows, selected=sel.mode if sel.upright else None,
        selection=sel, pareto=front, recordings=recordings, metrics=metrics, summaries=summaries,
        timing={"simulate": t_sim, "metrics": time.time() - t0 - t_sim},
        decision=decision, tie=decision.tie,
    )
    return res
