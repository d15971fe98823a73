"""Every mode-to-mode transition measured in physics.

The paper switches the transition matrix of a running network (section 5, Fig. 6: bound
-> mode 4 -> trot at steps 0, 1500, 2000) and shows that amplitude and period are held.
This module asks the same of a robot, for every ordered pair of the evaluated modes:

* **Runs.** Each run starts in mode ``a`` (the ramp-in and ``before_s`` seconds of
  settling) and switches to mode ``b`` at a control step chosen so that the switch falls
  at a wanted *gait phase*, then runs ``after_s`` seconds more. The gait phase is LF's
  oscillator phase from the network, ``atan2(-dx_1 / B, x_1) / 2 pi``
  (:func:`cpg_mj.robots.legs.oscillator_phase`): 0 with the LF foot furthest forward, 1/4 mid
  stance, 1/2 furthest back, 3/4 mid swing. ``phases`` equally spaced phases x ``seeds``
  seeds per pair; the switch step is the step of the first cycle after ``before_s`` whose
  phase is nearest the wanted one (a control step is 1/50 cycle at 2 Hz). The diagonal
  ``a -> a`` (a "switch" that changes nothing) is run as a control: it measures what the
  metrics give without a transition. All runs of a switch style go through
  :func:`cpg_mj.sim.simulation.simulate` in batches (one :class:`mujoco.batch.Batch` per batch, one
  schedule per simulation).
* **Switch styles.** ``instant``: the paper's switch of the target matrix.
  ``blend``: the coefficients ``c`` move linearly from the old matrix to the new one over
  ``blend_cycles`` gait cycles (:attr:`cpg_mj.sim.config.SimConfig.switch_blend_cycles`).
* **Per run** (:func:`measure_run`): upright from the switch to the end (the
  :class:`cpg_mj.metrics.measures.FallRule`; a fall before the switch is reported as such);
  *relock time in physics*: the footfalls are measured cycle by cycle from the recording
  (:func:`cpg_mj.metrics.footfalls.footfall_lag_series`: per main touchdown of LF, each
  foot's touchdown lag; the largest circular error against the new mode's intended lags;
  the same footfalls the gait term and the footfall measures read), and the relock is
  the first cycle after which their trailing 3-cycle
  median stays, up to the end, within the *target mode's own steady band*: the largest
  such median of its control runs ``b -> b`` (no switch) plus ``band_margin`` or one
  control step of footfall timing, whichever is larger
  (:func:`apply_relock`; a control run is judged against the other control runs' band,
  so the controls measure the test's false-fail rate, reported per target). A fixed
  ``tol`` would sit at some modes' steady-state error and count their bias as never
  relocking. ``None`` (JSON ``null``, CSV empty, "never" in the summary) when the run
  ends unlocked or fell; *relock time in the network*: on the network outputs ``x_i`` of
  the same run (the network is open loop, so these are the network alone), every cycle's
  error within ``tol`` up to the end: the measure of ``cpg-mj paper``'s Fig. 6 table (the
  network's steady error is about 0, so a fixed tolerance is right there); *peak tilt*: the largest
  ``acos(torso_up)`` from the switch to the end (deg); *speed dip*: mean forward speed
  over the ``window_cycles`` before the switch minus the lowest one-cycle moving
  average after it, within ``window_cycles`` (m/s, along the heading at the switch);
  *energy*: actuator work ``integral |tau qdot| dt`` over the ``window_cycles`` after the
  switch (J), and its excess over the control run ``b -> b`` of the same seed and phase.
* **Per pair** (:func:`summarize`): the above over seeds and phases; a pair is **safe**
  when every run stays upright and relocks in physics within ``safe_cycles`` cycles.

:func:`run_transitions` does the work and returns :class:`TransitionResults`;
:func:`write_transitions` writes ``transitions.json`` / ``.csv``, ``runs.csv``, the 8 x 8
heat maps and ``summary.txt``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from cpg_mj.metrics.physics import SPEED_DEFINITION, FallRule, detect_fall, quat_to_rpy
from cpg_mj.network import phase
from cpg_mj.network.cpg import CPGNetwork
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.network.schedule import Schedule
from cpg_mj.output.plots import plt
from cpg_mj.output.provenance import config_dict, git_commit, versions
from cpg_mj.output.runfolder import run_folder
from cpg_mj.robots.legs import oscillator_phase
from cpg_mj.sim.backends import plan_runs
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies.relock import (
    footfall_error_series,
    relock_cycles,
    relock_from_series,
    steady_bands,
)
from cpg_mj.studies.transitions_config import (  # noqa: F401 - the study's configuration, re-exported
    LOCK_TOL_CYCLES,
    MAX_RUNS,
    STYLES,
    TRANSITIONS_BOUNDS,
    TRANSITIONS_KEYS,
    TransitionConfig,
    TransitionsConfig,
    transitions_config,
)
from cpg_mj.util import io

MAX_BATCH_SAMPLES = 2_000_000
"""Most recorded samples (simulations x control steps) held at once, about 1 GB; a batch
is made smaller for long runs (results do not depend on the batch size)."""


# ------------------------------------------------------------------------------ switch steps
def switch_steps(cfg: SimConfig, modes: Sequence[TransitionMatrix], seeds: Sequence[int],
                 phases: Sequence[float], after_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Control steps at which a run of each (mode, seed) is at each wanted gait phase.

    The network is open loop, so the state it will have at every control step of a run
    is known before the run: it is integrated here from the run's own initial state (the
    same :func:`cpg_mj.sim.backends.plan_runs` the simulation uses), and for each wanted phase the
    step of the first cycle after ``after_s`` whose LF phase is nearest is chosen.

    Returns:
        ``(steps, achieved)``: arrays ``(len(modes), len(phases))`` of control steps and
        of the gait phases (cycles) the network has at them.
    """
    plan = plan_runs(dataclasses.replace(cfg, switch_blend_cycles=0.0), [Schedule.constant(m) for m in modes],
                 list(seeds))
    net = CPGNetwork(plan.net_params, list(modes), x0=plan.x0, v0=plan.v0)
    k0 = int(math.ceil(after_s * cfg.control_hz - 1e-9))
    per = int(math.ceil(cfg.control_hz / cfg.frequency_hz))
    ph = np.empty((len(modes), per))
    for k in range(k0 + per):
        if k >= k0:
            ph[:, k - k0] = oscillator_phase(net.outputs[:, 0], net.velocities[:, 0], plan.net_params.B)
        net.step(plan.cpg_substeps)
    steps = np.empty((len(modes), len(phases)), dtype=np.int64)
    got = np.empty((len(modes), len(phases)))
    for j, p in enumerate(phases):
        d = phase.circular_error(ph, p)
        best = np.argmin(d, axis=1)
        steps[:, j] = k0 + best
        got[:, j] = ph[np.arange(len(modes)), best]
    return steps, got


# ------------------------------------------------------------------------------ measures
def measure_run(rec, switch_step: int, to_mode: TransitionMatrix, cfg: SimConfig, window_cycles: float,
                tol: float = LOCK_TOL_CYCLES, rule: FallRule = FallRule()) -> dict:
    """What one transition run did (see the module docstring for every quantity).

    Args:
        rec: the run's recording (sample k is the state after k + 1 control steps).
        switch_step: the control step of the switch (the new mode acts from it on).
        to_mode: the mode switched to.
        cfg: the run's SimConfig.
        window_cycles: the energy and speed-dip window, cycles.
    """
    dt = cfg.control_dt
    period = 1.0 / cfg.frequency_hz
    ts = switch_step * dt
    t = np.asarray(rec["t"])
    fell_at, reason = detect_fall(rec, rec["standing_height"], rule)
    after = t >= ts
    upright = fell_at is None
    out = {
        "upright": upright,
        "fell_before_switch": (fell_at is not None and fell_at < ts),
        "fell_after_s": None if fell_at is None else float(fell_at - ts),
        "fall_reason": reason,
    }
    # relock: from two cycles before the switch (so the first event after it has a period)
    k_lo = max(0, switch_step - int(round(2 * period / dt)))
    net = np.asarray(rec["cpg_x"])[k_lo:]
    intended = to_mode.intended_lags
    # physics: the footfalls' 3-cycle median rule, here against ``tol``; the study re-judges
    # it against the target mode's own steady band (apply_relock)
    contact = np.asarray(rec["foot_contact"])[k_lo:]
    out["_physics_errors"] = (footfall_error_series(t[k_lo:], contact, dt, ts, intended, period)
                              if upright else None)
    out["relock_physics_cycles"] = relock_from_series(out["_physics_errors"], tol)
    # cpg_x[k] is the network output at the start of control step k, time k dt
    out["relock_network_cycles"] = relock_cycles(net, k_lo * dt, dt, ts, intended, period, tol)
    up = np.clip(np.asarray(rec["torso_up"])[after], -1.0, 1.0)
    out["peak_tilt_deg"] = float(np.degrees(np.arccos(up.min()))) if up.size else math.nan
    # speed along the heading at the switch; one-cycle moving average
    w = int(round(window_cycles * period / dt))
    c = int(round(period / dt))
    ks = int(np.searchsorted(t, ts - 1e-9))
    pos = np.asarray(rec["torso_pos"])
    _, _, yaw = quat_to_rpy(np.asarray(rec["torso_quat"])[ks])
    head = np.array([math.cos(float(yaw)), math.sin(float(yaw))])
    fwd = pos[:, :2] @ head
    lo, hi = max(0, ks - w), min(len(t) - 1, ks + w)
    out["speed_before_mps"] = float((fwd[ks] - fwd[lo]) / ((ks - lo) * dt)) if ks > lo else math.nan
    ma = (fwd[ks + c:hi + 1] - fwd[ks:hi + 1 - c]) / (c * dt)
    out["speed_min_after_mps"] = float(ma.min()) if ma.size else math.nan
    out["speed_dip_mps"] = out["speed_before_mps"] - out["speed_min_after_mps"]
    p = np.asarray(rec["power"])
    out["work_j"] = float(np.trapezoid(p[ks:hi + 1], t[ks:hi + 1]))
    return out


# ------------------------------------------------------------------------------ the study
@dataclasses.dataclass
class TransitionResults:
    """What :func:`run_transitions` measured.

    Attributes:
        config: the study.
        runs: one dict per run: ``style``, ``from``, ``to``, ``seed``, ``phase`` (wanted),
            ``switch_phase`` (achieved), ``switch_step``, ``switch_t``, and the
            quantities of :func:`measure_run` (plus ``excess_work_j``).
        pairs: one dict per (style, from, to), from :func:`summarize`.
        wall_s: wall time of the simulations and measures, s.
    """

    config: TransitionsConfig
    runs: list[dict]
    pairs: list[dict]
    wall_s: float

    def pair(self, style: str, a: str, b: str) -> dict:
        """The summary of one pair."""
        for p in self.pairs:
            if p["style"] == style and p["from"] == a and p["to"] == b:
                return p
        raise KeyError((style, a, b))


def transition_task(cfg: SimConfig, part: list, window_cycles: float, tol: float, style: str,
                    nthread: int = 0) -> list[dict]:
    """One batch of switched runs, measured: the unit of work sent to a worker. ``part``
    holds ``(from, to, seed, phase, switch_step, switch_phase)`` per run."""
    scheds = [Schedule(((0, a), (kk, b))) if kk > 0 else Schedule.constant(b) for a, b, _, _, kk, _ in part]
    recs = simulate(cfg, scheds, [s for _, _, s, _, _, _ in part], nthread=nthread)
    rows = []
    for (a, b, s, ph, kk, got), rec in zip(part, recs):
        row = {"style": style, "from": a.name, "to": b.name, "seed": s, "phase": ph, "switch_phase": got,
               "switch_step": kk, "switch_t": kk * cfg.control_dt}
        row.update(measure_run(rec, kk, b, cfg, window_cycles, tol))
        rows.append(row)
    return rows


def run_transitions(tc: TransitionsConfig, progress=None, nthread: int = 0, map_tasks=None) -> TransitionResults:
    """Simulate and measure every pair of ``tc`` in both switch styles (writes nothing).

    Args:
        tc: the study.
        progress: optional ``progress(done_runs, total_runs)``.
        nthread: batch threads (0: all cores).
        map_tasks: optional ``map_tasks(fn, argument tuples) -> results`` (a Dask
            cluster's): each batch of runs is one task; the results are the same.
    """
    t_start = time.time()
    seeds = list(range(tc.seeds))
    phases = tc.phase_list
    base = tc.style_config("instant")
    # switch steps per (from mode, seed, phase): they depend only on the run before the switch
    mseeds = [(m, s) for m in tc.modes for s in seeds]
    st, got = switch_steps(base, [m for m, _ in mseeds], [s for _, s in mseeds], phases, tc.before_s)
    where = {(m.name, s): j for j, (m, s) in enumerate(mseeds)}
    jobs = [(a, b, s, k) for a, b in tc.pairs for s in seeds for k in range(len(phases))]
    total = len(jobs) * len(STYLES)
    # recordings are kept per batch only: at most MAX_BATCH_SAMPLES samples (~0.5 kB each)
    size = max(1, min(tc.batch, MAX_BATCH_SAMPLES // base.steps))
    tasks = []
    for style in STYLES:
        cfg = tc.style_config(style)
        for lo in range(0, len(jobs), size):
            part = [(a, b, s, phases[k], int(st[where[(a.name, s)], k]), float(got[where[(a.name, s)], k]))
                    for a, b, s, k in jobs[lo:lo + size]]
            tasks.append((cfg, part, tc.window_cycles, tc.tol, style))
    runs: list[dict] = []
    if map_tasks is not None:
        for rows in map_tasks(transition_task, tasks):
            runs += rows
    else:
        for t in tasks:
            runs += transition_task(*t, nthread=nthread)
            if progress is not None:
                progress(len(runs), total)
    apply_relock(runs, tc)
    control = {(r["style"], r["to"], r["seed"], r["phase"]): r["work_j"] for r in runs if r["from"] == r["to"]}
    for r in runs:
        c = control.get((r["style"], r["to"], r["seed"], r["phase"]))
        r["excess_work_j"] = None if c is None else r["work_j"] - c
    return TransitionResults(tc, runs, summarize(runs, tc), time.time() - t_start)


def footfall_resolution(tc: TransitionsConfig) -> float:
    """The footfall lags' resolution, cycles: a touchdown is known to one control step, so
    a lag to ``control_dt x frequency_hz`` cycles, and two runs of the same phase can
    differ by that much."""
    return tc.sim.control_dt * tc.sim.frequency_hz


def apply_relock(runs: list[dict], tc: TransitionsConfig) -> None:
    """Relock times of every run against the target mode's own steady band.

    The band of mode b (per switch style) is the largest 3-cycle median phase error of its
    control runs ``b -> b`` (no switch) plus a margin: ``tc.band_margin`` or the footfalls'
    resolution (:func:`footfall_resolution`, one control step), the larger; a control run itself is
    judged against the band of the *other* control runs (leave one out), so its relock
    test is a real check of the band, whose failures are the target's false-fail rate. A
    control run that lost its footfalls for three cycles in a row (an infinite median) is
    left out of the band: it fails its own test, it does not widen the band to infinity.
    With fewer than two control runs the fixed ``tc.tol`` is the band.
    """
    bands = steady_bands(runs, "_physics_errors")
    margin = max(tc.band_margin, footfall_resolution(tc))
    seen: dict[tuple[str, str], int] = {}
    for r in runs:
        g = (r["style"], r["to"])
        vals = bands.get(g, [])
        if r["from"] == r["to"]:
            i = seen.get(g, 0)
            seen[g] = i + 1
            others = [v for v in vals[:i] + vals[i + 1:] if math.isfinite(v)]
            band = max(others) + margin if others else tc.tol
        else:
            finite = [v for v in vals if math.isfinite(v)]
            band = max(finite) + margin if len(finite) >= 2 else tc.tol
        r["relock_physics_cycles"] = relock_from_series(r.get("_physics_errors"), band)
        r["band_physics_cycles"] = float(band)
    for r in runs:
        r.pop("_physics_errors", None)


def _stat(values, fn):
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(fn(v)) if v else None


def summarize(runs: list[dict], tc: TransitionsConfig) -> list[dict]:
    """One row per (style, from, to): counts over seeds and phases, and safety.

    ``relock_physics_cycles_max`` is ``None`` when any run never relocked (``n_never``
    says how many); ``safe`` = every run upright after the switch and relocked in physics
    within ``safe_cycles``.
    """
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["style"], r["from"], r["to"]), []).append(r)
    out = []
    for (style, a, b), rs in groups.items():
        phys = [r["relock_physics_cycles"] for r in rs]
        netw = [r["relock_network_cycles"] for r in rs]
        never = sum(x is None for x in phys)
        never_net = sum(x is None for x in netw)
        n_up = sum(r["upright"] for r in rs)
        row = {
            "style": style, "from": a, "to": b, "control": a == b, "runs": len(rs),
            "n_upright": n_up, "n_fell": len(rs) - n_up,
            "n_never": never,
            "relock_physics_cycles_median": _stat(phys, np.median) if never == 0 else None,
            "relock_physics_cycles_max": _stat(phys, max) if never == 0 else None,
            "relock_physics_cycles_min": _stat(phys, min),
            "n_never_network": never_net,
            "relock_network_cycles_median": _stat(netw, np.median) if never_net == 0 else None,
            "relock_network_cycles_max": _stat(netw, max) if never_net == 0 else None,
            "peak_tilt_deg_max": _stat([r["peak_tilt_deg"] for r in rs], max),
            "peak_tilt_deg_mean": _stat([r["peak_tilt_deg"] for r in rs], np.mean),
            "speed_dip_mps_mean": _stat([r["speed_dip_mps"] for r in rs], np.mean),
            "speed_dip_mps_max": _stat([r["speed_dip_mps"] for r in rs], max),
            "work_j_mean": _stat([r["work_j"] for r in rs], np.mean),
            "excess_work_j_mean": _stat([r["excess_work_j"] for r in rs], np.mean),
        }
        row["band_physics_cycles"] = _stat([r.get("band_physics_cycles") for r in rs], max)
        if a == b:  # the control: how often the target's own steady runs fail its relock test
            late = [x is None or x > tc.safe_cycles for x in phys]
            row["false_fail_rate"] = float(np.mean(late)) if late else None
        mx = row["relock_physics_cycles_max"]
        row["safe"] = bool(n_up == len(rs) and never == 0 and mx is not None and mx <= tc.safe_cycles)
        out.append(row)
    return out


# ------------------------------------------------------------------------------ output
PAIR_COLUMNS = (
    "style", "from", "to", "control", "safe", "runs", "n_upright", "n_fell", "n_never",
    "relock_physics_cycles_median", "relock_physics_cycles_max", "relock_physics_cycles_min",
    "n_never_network", "relock_network_cycles_median", "relock_network_cycles_max",
    "peak_tilt_deg_max", "peak_tilt_deg_mean", "speed_dip_mps_mean", "speed_dip_mps_max",
    "work_j_mean", "excess_work_j_mean", "band_physics_cycles", "false_fail_rate",
)
RUN_COLUMNS = (
    "style", "from", "to", "seed", "phase", "switch_phase", "switch_step", "switch_t", "upright",
    "fell_before_switch", "fell_after_s", "relock_physics_cycles", "relock_network_cycles", "peak_tilt_deg",
    "speed_before_mps", "speed_min_after_mps", "speed_dip_mps", "work_j", "excess_work_j", "fall_reason",
    "band_physics_cycles",
)


def summary_text(res: TransitionResults) -> str:
    """The plain-language summary: which pairs are safe, per style."""
    tc = res.config
    n_mode = len(tc.modes)
    lines = [
        f"Transitions on {tc.sim.robot_name}: {n_mode * (n_mode - 1)} ordered pairs of {n_mode} modes x "
        f"{tc.seeds} seeds x {tc.phases} switch phases, switched after {tc.before_s:g} s, observed "
        f"{tc.after_s:g} s; instant switch and a linear blend of c over {tc.blend_cycles:g} cycles.",
        "safe = upright after the switch in every seed and phase AND the 3-cycle median footfall phase error "
        "back within the new mode's own steady band (its control runs' largest, plus "
        f"{max(tc.band_margin, footfall_resolution(tc)):g} cycles: the larger of the margin and one control step), "
        f"for good, within {tc.safe_cycles:g} cycles of the switch in every seed "
        "and phase.",
    ]
    for style in STYLES:
        rows = [p for p in res.pairs if p["style"] == style and not p["control"]]
        safe = [p for p in rows if p["safe"]]
        fell = [p for p in rows if p["n_fell"]]
        never = [p for p in rows if p["n_never"] and not p["n_fell"]]
        lines.append("")
        lines.append(f"[{style}] {len(safe)} of {len(rows)} pairs safe; {len(fell)} pairs with a fall; "
                     f"{len(never)} more with a run that never relocked.")
        for a in tc.modes:
            to = [p["to"] for p in safe if p["from"] == a.name]
            lines.append(f"  {a.name:>7s} -> {', '.join(to) if to else '(none)'}")
        if fell:
            lines.append("  falls: " + ", ".join(f"{p['from']}->{p['to']} ({p['n_fell']}/{p['runs']})" for p in fell))
        ctrl = [p for p in res.pairs if p["style"] == style and p["control"]]
        if ctrl:
            lines.append("  controls (a -> a), steady band and false-fail rate of the relock test: " + ", ".join(
                f"{p['from']} {format_value(p['band_physics_cycles'], '.3f')} cycles "
                f"{format_value(p.get('false_fail_rate'), '.0%')}" for p in ctrl))
    lines.append("")
    lines.append(f"{len(res.runs)} simulations, {res.wall_s:.0f} s wall time.")
    return "\n".join(lines) + "\n"


def format_value(x, spec: str = ".1f") -> str:
    return "never" if x is None else format(x, spec)


def heatmaps(res: TransitionResults, out: Path) -> list[Path]:
    """Three 8 x 8 heat maps (from = row, to = column), both styles side by side."""

    tc = res.config
    names = [m.name for m in tc.modes]
    n = len(names)
    specs = (
        ("heatmap_relock.png", "relock in physics, worst run (cycles; x = never or fell)",
         lambda p: p["relock_physics_cycles_max"], "viridis_r", (0, max(2 * tc.safe_cycles, 1))),
        ("heatmap_tilt.png", "peak tilt after the switch, worst run (deg)",
         lambda p: p["peak_tilt_deg_max"], "magma_r", (0, 45)),
        ("heatmap_falls.png", f"runs that fell (of {tc.seeds * tc.phases})",
         lambda p: p["n_fell"], "Reds", (0, tc.seeds * tc.phases)),
    )
    paths = []
    for fname, title, get, cmap, (vmin, vmax) in specs:
        fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
        for ax, style in zip(axes, STYLES):
            grid = np.full((n, n), np.nan)
            never = np.zeros((n, n), dtype=bool)
            safe = np.zeros((n, n), dtype=bool)
            for p in res.pairs:
                if p["style"] != style:
                    continue
                i, j = names.index(p["from"]), names.index(p["to"])
                v = get(p)
                if v is None:
                    never[i, j] = True
                else:
                    grid[i, j] = v
                safe[i, j] = p["safe"]
            im = ax.imshow(grid, cmap=cmap, vmin=vmin, vmax=vmax)
            for i in range(n):
                for j in range(n):
                    if never[i, j]:
                        ax.text(j, i, "x", ha="center", va="center", color="red", fontsize=14, weight="bold")
                    elif np.isfinite(grid[i, j]):
                        val = grid[i, j]
                        txt = f"{val:.0f}" if fname == "heatmap_falls.png" else f"{val:.1f}"
                        frac = (val - vmin) / (vmax - vmin) if vmax > vmin else 0
                        ax.text(j, i, txt, ha="center", va="center", fontsize=8,
                                color="white" if frac > 0.6 else "black",
                                weight="bold" if safe[i, j] and i != j else "normal")
                    if i == j:
                        ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="grey", lw=1, ls=":"))
            ax.set_xticks(range(n), names, rotation=45, ha="right")
            ax.set_yticks(range(n), names)
            ax.set_xlabel("to")
            ax.set_ylabel("from")
            label = "instant switch" if style == "instant" else f"blend over {tc.blend_cycles:g} cycles"
            nsafe = sum(p["safe"] for p in res.pairs if p["style"] == style and not p["control"])
            ax.set_title(f"{label}: {nsafe} safe pairs (bold)")
            fig.colorbar(im, ax=ax, shrink=0.8, label=title.split(",")[0])
        fig.suptitle(f"{tc.sim.robot_name}: {title}; diagonal = control runs (no switch)")
        fig.text(0.5, 0.005, "legend: cell colour and number = the value (colour bar); red x = never relocked or fell; "
                 "bold number = a safe pair; dotted square = control run (from = to)", ha="center", va="bottom",
                 fontsize=9)
        p = out / fname
        with io.atomic_path(p, ".png") as tmp:
            fig.savefig(tmp, dpi=90, format="png")
        plt.close(fig)
        paths.append(p)
    return paths


@run_folder("transitions", lambda res, out_dir: TRANSITION_FILES)
def write_transitions(res: TransitionResults, out_dir) -> Path:
    """Write the study's files into ``out_dir``; every file atomically.

    Files: ``transitions.json`` (settings, versions, pairs, runs), ``transitions.csv``
    (one row per pair and style), ``runs.csv`` (one row per run), ``heatmap_relock.png``,
    ``heatmap_tilt.png``, ``heatmap_falls.png``, ``summary.txt``.
    """

    out = io.ensure_dir(out_dir)
    tc = res.config
    doc = {
        "robot": tc.sim.robot_name,
        "modes": [{"name": m.name, "c": list(m.flat)} for m in tc.modes],
        "settings": {k: getattr(tc, k) for k in ("seeds", "phases", "blend_cycles", "before_s", "after_s",
                                                 "window_cycles", "safe_cycles", "tol")},
        "sim": config_dict(tc.style_config("instant")),
        "config": config_dict(tc),
        "safe_definition": summary_text(res).splitlines()[1],
        "speed_definition": SPEED_DEFINITION + "; here the window starts at the switch",
        "versions": versions(), "git_commit": git_commit(), "wall_s": res.wall_s,
        "pairs": res.pairs, "runs": res.runs,
    }
    heatmaps(res, out)
    io.write_text(out / "transitions.csv", io.csv_text(PAIR_COLUMNS, res.pairs))
    io.write_text(out / "runs.csv", io.csv_text(RUN_COLUMNS, res.runs))
    io.write_text(out / "summary.txt", summary_text(res))
    io.write_json(out / "transitions.json", doc)
    return out


TRANSITION_FILES = ("heatmap_relock.png", "heatmap_tilt.png", "heatmap_falls.png", "transitions.csv", "runs.csv",
                    "summary.txt", "transitions.json")
"""The files :func:`write_transitions` writes."""

