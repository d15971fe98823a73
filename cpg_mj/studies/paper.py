"""Reproduction of the paper's results: Tables 1 and 3, Fig. 4, Fig. 6, the dead zone.

Each function returns data (plain dicts and arrays); :mod:`cpg_mj.output.plots` draws them and
:func:`reproduce` writes everything into a folder.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np

from cpg_mj.network import phase
from cpg_mj.network.constraints import PAPER_CONSTRAINTS, enumerate_modes
from cpg_mj.network.cpg import CPGNetwork, dead_band_cycles, run_network
from cpg_mj.network.modes import PAPER_MODES, TransitionMatrix
from cpg_mj.network.params import DEAD_ZONES, CPGParams
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.output import plots
from cpg_mj.output.runfolder import check_run_dir, finish_run, writing_run
from cpg_mj.util import io

FIG6_SCHEDULE = "0:bound,1500:mode4,2000:trot"
"""Section 5: bound, mode 4 and trot selected at steps 0, 1500 and 2000."""
FIG6_STEPS = 3000
FIG4_STEPS = 3000
PAPER_FILES = ("table3_modes.json", "fig4_walk.npz", "fig4_walk.png", "fig6_switching.npz",
               "fig6_switching.png", "table3_gaits.png", "summary.json")
"""What :func:`reproduce` writes (and ``manifest.json`` last, listing them)."""

LOCK_TOL_CYCLES = 0.05
AMPLITUDE_TOL = 0.05
PERIOD_TOL = 0.02


@dataclasses.dataclass(frozen=True)
class LockResult:
    """Steady state of one mode: errors in cycles, amplitude and period ratios.

    Attributes:
        mode: mode name.
        errors: circular phase error of each CPG against the intended lag (cycles).
        amplitude_ratio: measured amplitude of each CPG over 2A.
        period_ratio: measured period of each CPG over 2 pi / B.
    """

    mode: str
    errors: np.ndarray
    amplitude_ratio: np.ndarray
    period_ratio: np.ndarray

    @property
    def locked(self) -> bool:
        return bool(
            np.all(self.errors <= LOCK_TOL_CYCLES)
            and np.all(np.abs(self.amplitude_ratio - 1) <= AMPLITUDE_TOL)
            and np.all(np.abs(self.period_ratio - 1) <= PERIOD_TOL)
        )


def steady_state(
    params: CPGParams,
    modes: Sequence[TransitionMatrix] = PAPER_MODES,
    steps: int = 4000,
    window: int = 1000,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> list[LockResult]:
    """Run every mode from the same initial state and measure its last ``window`` steps."""
    net = CPGNetwork(params, list(modes), x0=x0, v0=v0)
    rec = np.empty((window, net.batch, net.n))
    for s in range(steps):
        net.step()
        if s >= steps - window:
            rec[s - (steps - window)] = net.outputs
    out = []
    for j, m in enumerate(modes):
        r = phase.measure(rec[:, j], params.dt)
        out.append(
            LockResult(
                m.name,
                r.errors(m.intended_lags),
                r.amplitudes / (2 * params.A),
                r.periods / params.period,
            )
        )
    return out


def dead_zone_study(base: CPGParams = CPGParams(), random_starts: int = 32, seed: int = 0) -> dict:
    """Measure each dead-zone reading on the 8 modes (README section "The dead zone").

    For each reading: the steady state from the paper's initial values (errors,
    amplitudes, periods, locked or not) and the worst error over ``random_starts``
    initial states drawn uniformly from [-1, 1] for every x and dx/dt.
    """
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-1, 1, size=(random_starts, 2, base.n + 1))
    out = {}
    for reading in DEAD_ZONES:
        p = base.replace(dead_zone=reading)
        paper = steady_state(p)
        modes = [m for m in PAPER_MODES for _ in range(random_starts)]
        res = steady_state(
            p, modes, x0=np.tile(starts[:, 0], (8, 1)), v0=np.tile(starts[:, 1], (8, 1))
        )
        worst_random = max(float(np.max(r.errors)) for r in res)
        locked_random = sum(r.locked for r in res) / len(res)
        out[reading] = {
            "paper_start": paper,
            "modes_locked": sum(r.locked for r in paper),
            "max_error_cycles": max(float(np.max(r.errors)) for r in paper),
            "max_amplitude_dev": max(float(np.max(np.abs(r.amplitude_ratio - 1))) for r in paper),
            "random_worst_error_cycles": worst_random,
            "random_locked_fraction": locked_random,
            "dead_band_cycles": dead_band_cycles(p),
        }
    return out


def relock_report(params: CPGParams, schedule: Schedule, steps: int, rec: dict | None = None) -> list[dict]:
    """For each schedule window: cycles from the switch until the lock holds (<= 0.05)."""
    rec = rec if rec is not None else run_network(params, schedule, steps)
    times, lags = phase.lag_series(rec["x"], params.dt)
    entries = schedule.entries
    out = []
    for k, (s, m) in enumerate(entries):
        end = entries[k + 1][0] if k + 1 < len(entries) else steps
        err = phase.circular_error(lags, m.intended_lags).max(axis=1)
        t = phase.relock_time(times, err, s * params.dt, end * params.dt, LOCK_TOL_CYCLES)
        sel = (times >= s * params.dt) & (times < end * params.dt)
        final = float(err[sel][-1]) if sel.any() else float("nan")
        out.append(
            {
                "mode": m.name,
                "from_step": s,
                "to_step": end,
                "window_cycles": (end - s) * params.dt / params.period,
                "relock_cycles": t / params.period,
                "final_error_cycles": final,
            }
        )
    return out


def reproduce(out_dir: str | Path, params: CPGParams = CPGParams(), progress=print) -> dict:
    """Write the paper's tables and figures into ``out_dir``; return the numbers.

    Everything is computed before anything is written, so parameters that make the
    network diverge leave no folder or file behind.
    """
    io.check_dir_creatable(out_dir)
    check_run_dir(out_dir, "paper")  # a folder of other files is refused before any work
    modes = enumerate_modes(4, PAPER_CONSTRAINTS)
    table = [{"name": m.name, "c": list(m.flat), "targets": list(m.targets), "lags": m.intended_lags.tolist()} for m in modes]
    walk = run_network(params, Schedule.constant(PAPER_MODES[0]), FIG4_STEPS)
    sched = parse_schedule(FIG6_SCHEDULE)
    fig6 = run_network(params, sched, FIG6_STEPS)
    relock = relock_report(params, sched, FIG6_STEPS, fig6)
    locks = steady_state(params)

    with writing_run(out_dir, "paper", PAPER_FILES) as out:  # locked while it writes
        io.write_json(out / "table3_modes.json", table)
        progress(f"Table 3: {len(modes)} modes satisfy the four constraints: {', '.join(m.name for m in modes)}")
        io.save_npz(out / "fig4_walk.npz", **walk)
        plots.signals_figure(walk, params, out / "fig4_walk.png", title="Fig. 4: walk mode")
        io.save_npz(out / "fig6_switching.npz", **fig6)
        plots.signals_figure(
            fig6, params, out / "fig6_switching.png", schedule=sched,
            title="Fig. 6: bound -> mode 4 -> trot", show_b=True,
        )
        for r in relock:
            progress(
                f"Fig. 6 {r['mode']:>6s} from step {r['from_step']:4d}: relocked after "
                f"{r['relock_cycles']:.2f} of {r['window_cycles']:.1f} cycles, final error "
                f"{r['final_error_cycles']:.3f} cycles"
            )
        lock_rows = [
            {
                "mode": r.mode,
                "max_error_cycles": float(np.max(r.errors)),
                "amplitude_ratio": r.amplitude_ratio.tolist(),
                "period_ratio": r.period_ratio.tolist(),
                "locked": r.locked,
            }
            for r in locks
        ]
        plots.gait_phase_figure(modes, out / "table3_gaits.png")
        summary = {
            "params": dataclasses.asdict(params),
            "tau": float(fig6["tau"]),
            "modes": table,
            "steady_state": lock_rows,
            "fig6_relock": relock,
        }
        io.write_json(out / "summary.json", summary)
        finish_run(out, "paper", PAPER_FILES, command="paper")
    progress(f"wrote {out}/: table3_modes.json, table3_gaits.png, fig4_walk.png, fig6_switching.png, summary.json")
    return summary
