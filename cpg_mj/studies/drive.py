"""Gait selection by commanded speed, and the baselines it is compared with.

The paper's title promises an *automatic selection* of locomotion signals; its section 5
leaves the selection "based on some evaluation criteria, e.g. energy consumption". Here the
selection follows a commanded speed:

* **Speed table** (:func:`speed_table`): every mode evaluated at a few gait frequencies
  (:func:`cpg_mj.selection.evaluation.evaluate_modes` at each frequency, so its numbers are
  ``cpg-mj evaluate --frequency F``'s): forward speed, cost of transport, whether every
  seed stayed upright, and the evaluation's *criterion at a given speed*: its weighted
  total score without the speed term (at a commanded speed every mode that reaches it
  has the same speed), ``sum_{k != speed} w_k term_k / sum_{k != speed} w_k``. A table
  can be written and read back (``speed_table.json``), so the CoT-speed range
  (:mod:`cpg_mj.studies.speedrange`) can replace it.
* **Reaching a speed** (:meth:`SpeedTable.reach`): a mode reaches ``v`` if ``v`` lies on a
  segment between two neighbouring table frequencies where the mode was upright and its
  speed rises; the frequency is interpolated linearly on that segment (the first such
  segment), and so is the criterion.
* **Selector** (:func:`plan_selector`): every control step it takes the current command
  ``v``; the preferred mode is the one with the best criterion among those reaching ``v``.
  It switches from the current mode only (a) after a minimum dwell since the last switch,
  (b) when the preferred mode's criterion beats the current one's by ``hysteresis`` (or
  the current mode cannot reach ``v``), and (c) along a transition measured safe by
  ``cpg-mj transitions``: the first hop of the shortest safe route, any number of hops,
  to the best mode that has one (:func:`next_mode`).
  The gait frequency is the current mode's frequency for ``v``, approached at most
  ``max_rate_hz_s``. The selector is feed-forward: it uses the command and the table,
  not the measured speed (the network is open loop as well), so its decisions are made
  before the physics runs, exactly as they would be step by step.
* **Baselines** on the same command: each fixed mode with its frequency adapted the same
  way (clamped to its range where it cannot reach the command, and that time reported),
  and a threshold switcher (walk below ``v1``, trot from ``v1``, gallop from ``v2``,
  switching instantly at the thresholds, as model-based controllers commonly do).
* **Measures** (:func:`drive_metrics`, over ``t >= settle_s``): energy per metre (work
  over the distance travelled: the displacements along the heading of consecutive half
  seconds, summed), speed tracking error (RMS of the 1 s centred moving-average speed
  along the heading minus the command), falls and number of switches. Speed and distance
  are defined once for every study (:data:`cpg_mj.metrics.physics.SPEED_DEFINITION`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from cpg_mj.metrics.physics import SPEED_DEFINITION, detect_fall, path_length
from cpg_mj.metrics.physics import moving_speed as physics_moving_speed
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.network.schedule import Schedule
from cpg_mj.output import render
from cpg_mj.output.plots import plt
from cpg_mj.output.provenance import config_dict, git_commit, versions
from cpg_mj.output.runfolder import run_folder
from cpg_mj.selection.config import EvalConfig
from cpg_mj.selection.evaluation import evaluate_modes
from cpg_mj.selection.scoring import Weights
from cpg_mj.selection.terms import TERMS
from cpg_mj.sim.config import MAX_FREQUENCY_HZ, SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies import drive_inputs
from cpg_mj.studies.drive_config import (  # noqa: F401 - the drive's configuration, re-exported
    DEFAULT_COMMAND,
    DEFAULT_FREQUENCIES,
    DRIVE_BOUNDS,
    DRIVE_KEYS,
    MAX_SAMPLES,
    MAX_SPEED_MPS,
    Command,
    DriveConfig,
    DriveError,
    check_size,
    drive_config,
    parse_command,
)
from cpg_mj.studies.routes import next_mode
from cpg_mj.util import io


# ------------------------------------------------------------------------------ speed table
@dataclasses.dataclass(frozen=True)
class SpeedTable:
    """Speed, cost of transport and criterion of each mode at each gait frequency.

    Arrays are (modes, frequencies); ``upright`` is True where every seed stayed up.
    """

    robot: str
    modes: tuple[str, ...]
    frequencies: tuple[float, ...]
    speed: np.ndarray
    cot: np.ndarray
    criterion: np.ndarray
    upright: np.ndarray

    def _segment(self, mode: str, v: float):
        i = self.modes.index(mode)
        s, ok = self.speed[i], self.upright[i]
        for j in range(len(self.frequencies) - 1):
            if ok[j] and ok[j + 1] and s[j + 1] > s[j] and s[j] <= v <= s[j + 1]:
                u = (v - s[j]) / (s[j + 1] - s[j])
                return i, j, u
        return None

    def reach(self, mode: str, v: float) -> tuple[float, float] | None:
        """``(frequency Hz, criterion)`` at which ``mode`` reaches ``v`` m/s, or None."""
        seg = self._segment(mode, v)
        if seg is None:
            return None
        i, j, u = seg
        f = self.frequencies[j] + u * (self.frequencies[j + 1] - self.frequencies[j])
        c = self.criterion[i, j] + u * (self.criterion[i, j + 1] - self.criterion[i, j])
        return float(f), float(c)

    def clamp(self, mode: str, v: float) -> float:
        """The frequency of ``mode`` nearest to reaching ``v``: its slowest or fastest upright one."""
        i = self.modes.index(mode)
        ok = np.flatnonzero(self.upright[i])
        if ok.size == 0:
            return float(self.frequencies[0])
        j = ok[np.argmin(np.abs(self.speed[i, ok] - v))]
        return float(self.frequencies[j])

    def best(self, v: float, among: Sequence[str] | None = None) -> tuple[str, float, float] | None:
        """The mode with the best criterion among those reaching ``v``: ``(mode, Hz, criterion)``."""
        out = None
        for m in among if among is not None else self.modes:
            r = self.reach(m, v)
            if r is not None and (out is None or r[1] > out[2]):
                out = (m, r[0], r[1])
        return out

    def fastest(self) -> tuple[str, float]:
        i, j = np.unravel_index(np.argmax(np.where(self.upright, self.speed, -np.inf)), self.speed.shape)
        return self.modes[i], float(self.speed[i, j])

    def to_dict(self) -> dict:
        return {"robot": self.robot, "modes": list(self.modes), "frequencies": list(self.frequencies),
                "speed_mps": self.speed.tolist(), "cost_of_transport": self.cot.tolist(),
                "criterion": self.criterion.tolist(), "upright": self.upright.tolist()}

    @classmethod
    def from_dict(cls, d: dict, where: str = "speed table") -> "SpeedTable":
        try:
            modes = tuple(str(m) for m in d["modes"])
            freqs = tuple(float(f) for f in d["frequencies"])
            shape = (len(modes), len(freqs))
            arr = {k: np.array(io.decode_non_finite(d[k]), dtype=float).reshape(shape)
                   for k in ("speed_mps", "cost_of_transport", "criterion")}
            up = np.array(d["upright"], dtype=bool).reshape(shape)
        except (KeyError, TypeError, ValueError) as e:
            raise DriveError(f"{where}: not a speed table ({e})") from None
        if len(freqs) < 2 or any(not (0 < f <= MAX_FREQUENCY_HZ) for f in freqs) or list(freqs) != sorted(set(freqs)):
            raise DriveError(f"{where}: frequencies must be >= 2 increasing values in (0, {MAX_FREQUENCY_HZ:g}] Hz")
        if not np.all(np.isfinite(arr["speed_mps"][up])):
            raise DriveError(f"{where}: speeds must be finite where upright")
        return cls(str(d.get("robot", "")), modes, freqs, arr["speed_mps"], arr["cost_of_transport"],
                   arr["criterion"], up)


def criterion(row: dict, weights: Weights) -> float:
    """The evaluation's weighted score of a ``scores.json`` row without its speed term."""
    w = weights.as_dict()
    keys = [k for k in TERMS if k != "speed"]
    tot = sum(w[k] for k in keys)
    if not row["upright"] or tot <= 0:
        return 0.0
    return float(sum(w[k] * row[k] for k in keys) / tot)


def speed_table(sim: SimConfig, modes: Sequence[TransitionMatrix], frequencies=DEFAULT_FREQUENCIES,
                seconds: float = 10.0, seeds: int = 1, weights: Weights = Weights(), nthread: int = 0) -> SpeedTable:
    """Measure every mode at every frequency (one ``evaluate`` batch per frequency).

    A small stand-in for the CoT-speed range: it can be replaced by any table with
    the same fields (:meth:`SpeedTable.from_dict`).
    """

    freqs = tuple(sorted(float(f) for f in frequencies))
    shape = (len(modes), len(freqs))
    speed, cot, crit = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    up = np.zeros(shape, dtype=bool)
    names = [m.name for m in modes]
    for j, f in enumerate(freqs):
        cfg = EvalConfig(sim=dataclasses.replace(sim, frequency_hz=f, seconds=seconds, switch_blend_cycles=0.0),
                         seeds=seeds, weights=weights, modes=tuple(modes))
        res = evaluate_modes(cfg, progress=False, nthread=nthread)
        for row in res.table:
            i = names.index(row["name"])
            speed[i, j], cot[i, j] = row["forward_speed_mps"], row["cost_of_transport"]
            crit[i, j], up[i, j] = criterion(row, weights), row["upright"]
    return SpeedTable(sim.robot_name, tuple(names), freqs, speed, cot, crit, up)


# ------------------------------------------------------------------------------ controllers
@dataclasses.dataclass(frozen=True)
class Plan:
    """What a controller does at every control step: mode names and gait frequencies."""

    name: str
    modes: tuple[str, ...]
    frequency: np.ndarray
    unreached_s: float

    def schedule(self, by_name: dict[str, TransitionMatrix]) -> Schedule:
        entries = [(0, by_name[self.modes[0]])]
        for k in range(1, len(self.modes)):
            if self.modes[k] != self.modes[k - 1]:
                entries.append((k, by_name[self.modes[k]]))
        return Schedule(tuple(entries))

    def frequency_entries(self) -> list[tuple[int, float]]:
        f = self.frequency
        return [(0, float(f[0]))] + [(k, float(f[k])) for k in range(1, len(f)) if f[k] != f[k - 1]]

    @property
    def switches(self) -> int:
        return sum(a != b for a, b in zip(self.modes, self.modes[1:]))


def _rate_limit(target: np.ndarray, dt: float, rate: float, f0: float) -> np.ndarray:
    out = np.empty_like(target)
    f = f0
    step = rate * dt
    for k, g in enumerate(target):
        f = f + max(-step, min(step, g - f))
        out[k] = round(f, 9)
    return out


def plan_selector(cmd: Command, table: SpeedTable, steps: int, dt: float, safe: set | None,
                  dwell_s: float = 3.0, hysteresis: float = 0.01, max_rate_hz_s: float = 1.0,
                  among: Sequence[str] | None = None) -> Plan:
    """The criterion-driven selector (see the module docstring), step by step."""
    among = list(among if among is not None else table.modes)
    v = cmd.at(np.arange(steps) * dt)
    first = table.best(float(v[0]), among)
    cur = first[0]
    last = 0.0
    modes, target = [], np.empty(steps)
    unreached = 0
    for k in range(steps):
        t, vk = k * dt, float(v[k])
        pref = table.best(vk, among)
        if pref is not None and pref[0] != cur and t - last >= dwell_s:
            nxt = next_mode(table, vk, cur, among, safe, hysteresis)
            if nxt is not None:
                cur, last = nxt, t
        r = table.reach(cur, vk)
        if r is None:
            unreached += 1
        target[k] = r[0] if r is not None else table.clamp(cur, vk)
        modes.append(cur)
    f = _rate_limit(target, dt, max_rate_hz_s, float(target[0]))
    return Plan("selector", tuple(modes), f, unreached * dt)


def plan_fixed(cmd: Command, table: SpeedTable, mode: str, steps: int, dt: float,
               max_rate_hz_s: float = 1.0) -> Plan:
    """One mode throughout, its frequency set to reach the command (clamped to its range)."""
    v = cmd.at(np.arange(steps) * dt)
    target, unreached = np.empty(steps), 0
    for k in range(steps):
        r = table.reach(mode, float(v[k]))
        unreached += r is None
        target[k] = r[0] if r is not None else table.clamp(mode, float(v[k]))
    return Plan(f"fixed {mode}", (mode,) * steps, _rate_limit(target, dt, max_rate_hz_s, float(target[0])),
                unreached * dt)


def plan_threshold(cmd: Command, table: SpeedTable, steps: int, dt: float, v1: float, v2: float,
                   max_rate_hz_s: float = 1.0) -> Plan:
    """Walk below ``v1``, trot from ``v1``, gallop from ``v2``; instant switches at the thresholds."""
    v = cmd.at(np.arange(steps) * dt)
    modes, target, unreached = [], np.empty(steps), 0
    for k in range(steps):
        m = "walk" if v[k] < v1 else ("trot" if v[k] < v2 else "gallop")
        r = table.reach(m, float(v[k]))
        unreached += r is None
        target[k] = r[0] if r is not None else table.clamp(m, float(v[k]))
        modes.append(m)
    return Plan("threshold walk/trot/gallop", tuple(modes),
                _rate_limit(target, dt, max_rate_hz_s, float(target[0])), unreached * dt)


# ------------------------------------------------------------------------------ measures
def moving_speed(rec, window_s: float = 1.0) -> np.ndarray:
    """Torso speed along its heading, centred moving average over ``window_s`` (NaN near the
    ends; :data:`cpg_mj.metrics.physics.SPEED_DEFINITION`)."""
    t = np.asarray(rec["t"])
    return physics_moving_speed(rec["torso_pos"], rec["torso_quat"], float(t[1] - t[0]), window_s)


def drive_metrics(rec, plan: Plan, cmd: Command, settle_s: float = 2.0) -> dict:
    """Energy per metre, tracking RMS, falls and switches of one controller's run."""
    t = np.asarray(rec["t"])
    sel = t >= settle_s
    fell_at, reason = detect_fall(rec, rec["standing_height"])
    dt = float(t[1] - t[0])
    path = path_length(np.asarray(rec["torso_pos"])[sel], np.asarray(rec["torso_quat"])[sel], dt)
    work = float(np.trapezoid(np.asarray(rec["power"])[sel], t[sel]))
    v = moving_speed(rec)
    err = (v - cmd.at(t - dt))[sel]  # sample k is the state after k + 1 steps
    err = err[np.isfinite(err)]
    return {
        "controller": plan.name, "upright": fell_at is None, "fell_at": fell_at, "fall_reason": reason,
        "switches": plan.switches, "path_m": path, "work_j": work,
        "energy_per_m_j": work / path if path > 0.01 else math.inf,
        "tracking_rms_mps": float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
        "mean_speed_mps": path / float(t[sel][-1] - t[sel][0]),
        "unreached_s": plan.unreached_s,
        "modes_used": sorted(set(plan.modes)),
    }


# ------------------------------------------------------------------------------ the run
def load_safe_pairs(path, style: str = "instant") -> set:
    """The (from, to) pairs marked safe in a ``transitions.json``."""
    return drive_inputs.safe_pairs(path, style, DriveError)


def check_reachable(cmd: Command, table: SpeedTable) -> None:
    """Every commanded speed must be reached by some mode (never silently capped)."""
    for t, v in zip(cmd.times, cmd.speeds):
        if table.best(v) is None:
            m, vmax = table.fastest()
            raise DriveError(
                f"command {t:g}:{v:g}: no mode reaches {v:g} m/s on {table.robot} between "
                f"{table.frequencies[0]:g} and {table.frequencies[-1]:g} Hz (fastest: {m} at {vmax:.3f} m/s; "
                "slowest speeds are each mode's speed at the lowest frequency)"
            )


def run_drive(sim: SimConfig, cmd: Command, table: SpeedTable, modes: Sequence[TransitionMatrix],
              safe: set | None, seeds: Sequence[int] = (0,), thresholds=(0.2, 0.45), dwell_s: float = 3.0,
              hysteresis: float = 0.01, max_rate_hz_s: float = 1.0, nthread: int = 0) -> dict:
    """Run the selector and every baseline on the same command, one batch; measure them.

    Returns:
        ``{"plans": [Plan], "recordings": {name: [Recording per seed]}, "metrics": [dict]}``.
    """
    check_reachable(cmd, table)
    by_name = {m.name: m for m in modes}
    for need in ("walk", "trot", "gallop"):
        if need not in by_name or need not in table.modes:
            raise DriveError(f"the threshold baseline needs mode {need!r} in the modes and the speed table")
    missing = [m for m in by_name if m not in table.modes]
    if missing:
        raise DriveError(f"the speed table has no row for mode {missing[0]!r}")
    steps, dt = sim.steps, sim.control_dt
    names = [m.name for m in modes]
    plans = [plan_selector(cmd, table, steps, dt, safe, dwell_s, hysteresis, max_rate_hz_s, names)]
    plans += [plan_fixed(cmd, table, m, steps, dt, max_rate_hz_s) for m in names]
    plans.append(plan_threshold(cmd, table, steps, dt, thresholds[0], thresholds[1], max_rate_hz_s))
    jobs = [(p, s) for p in plans for s in seeds]
    check_size(len(jobs), steps)
    recs = simulate(sim, [p.schedule(by_name) for p, _ in jobs], [s for _, s in jobs], nthread=nthread,
                    frequencies=[p.frequency_entries() for p, _ in jobs])
    out_recs: dict[str, list] = {}
    rows = []
    for (p, s), rec in zip(jobs, recs):
        out_recs.setdefault(p.name, []).append(rec)
        row = drive_metrics(rec, p, cmd)
        row["seed"] = s
        rows.append(row)
    return {"plans": plans, "recordings": out_recs, "metrics": rows}


def aggregate_metrics(rows: list[dict]) -> list[dict]:
    """Per controller: means over seeds (falls counted), best energy per metre first."""
    out = {}
    for r in rows:
        out.setdefault(r["controller"], []).append(r)
    table = []
    for name, rs in out.items():
        table.append({
            "controller": name, "seeds": len(rs), "falls": sum(not r["upright"] for r in rs),
            "switches": rs[0]["switches"],
            "energy_per_m_j": float(np.mean([r["energy_per_m_j"] for r in rs])),
            "tracking_rms_mps": float(np.mean([r["tracking_rms_mps"] for r in rs])),
            "mean_speed_mps": float(np.mean([r["mean_speed_mps"] for r in rs])),
            "unreached_s": rs[0]["unreached_s"], "modes_used": rs[0]["modes_used"],
        })
    return table


def speed_plot(res: dict, cmd: Command, path: Path, title: str) -> Path:
    """Speed against command for the selector, its modes as coloured bands; frequency below."""

    plan = res["plans"][0]
    rec = res["recordings"][plan.name][0]
    t = np.asarray(rec["t"])
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, height_ratios=(3, 1.3),
                                 constrained_layout=True)
    colors = plt.get_cmap("tab10")
    names = sorted(set(plan.modes), key=plan.modes.index)
    k0 = 0
    for k in range(1, len(plan.modes) + 1):
        if k == len(plan.modes) or plan.modes[k] != plan.modes[k0]:
            c = colors(names.index(plan.modes[k0]) % 10)
            for a in (ax, bx):
                a.axvspan(t[k0] - t[0], t[k - 1], color=c, alpha=0.18, lw=0)
            ax.text(0.5 * (t[k0] + t[k - 1]), 0.02, plan.modes[k0], transform=ax.get_xaxis_transform(),
                    ha="center", fontsize=9, color=c)
            k0 = k
    ax.step(cmd.times + (t[-1],), cmd.speeds + (cmd.speeds[-1],), where="post", color="k", lw=1.5, label="command")
    ax.plot(t, moving_speed(rec), color="tab:blue", lw=1.5, label="selector (1 s moving average)")
    thr = res["recordings"].get("threshold walk/trot/gallop")
    if thr:
        ax.plot(t, moving_speed(thr[0]), color="tab:red", lw=1, alpha=0.7, label="threshold switcher")
    ax.set_ylabel("speed, m/s")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title)
    bx.plot(t, plan.frequency, color="tab:blue")
    bx.set_ylabel("gait freq., Hz")
    bx.set_xlabel("time, s")
    with io.atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def drive_video(res: dict, cmd: Command, sim: SimConfig, path: Path) -> str | None:
    """The selector's run as a video: mode, commanded and actual speed, time on screen.

    Returns None, or the one-line reason there is no video (no working OpenGL backend).
    """

    problem = render.gl_problem()
    if problem is not None:
        return problem
    plan = res["plans"][0]
    rec = res["recordings"][plan.name][0]
    v = moving_speed(rec)
    t = np.asarray(rec["t"])
    vc = cmd.at(t - sim.control_dt)
    spec = sim.robot
    cam = render.Camera(spec.load_model(), spec.camera)
    try:
        render.write_video(cam, rec, path, "", label_at=lambda k: (
            f"{plan.modes[k]}  {plan.frequency[k]:.2f} Hz  cmd {vc[k]:.2f}  actual "
            f"{'  -  ' if not np.isfinite(v[k]) else f'{v[k]:.2f}'} m/s  t {t[k]:5.1f} s"))
    finally:
        cam.close()
    return None


METRIC_COLUMNS = ("controller", "seeds", "falls", "switches", "energy_per_m_j", "tracking_rms_mps",
                  "mean_speed_mps", "unreached_s", "modes_used")


@run_folder("drive", lambda *a, **k: drive_files(*a, **k))
def write_drive(res: dict, cmd: Command, table: SpeedTable, sim: SimConfig, out_dir, settings: dict,
                video: bool = True, say=print) -> Path:
    """The run folder: drive.json, controllers.csv, speed_table.json, speed.png, recordings,
    selector.mp4 (unless ``video`` is False or rendering is unavailable, said in one line)."""

    out = io.ensure_dir(out_dir)
    io.ensure_dir(out / "recordings")
    plan = res["plans"][0]
    for name, recs in res["recordings"].items():
        fname = name.replace(" ", "_").replace("/", "-")
        for rec in recs:
            io.save_recording(out / "recordings" / f"{fname}_seed{rec.seed}.npz", rec)
    t = np.asarray(res["recordings"][plan.name][0]["t"])
    io.save_npz(out / "selector_plan.npz", t=t, command=cmd.at(t - sim.control_dt), frequency=plan.frequency,
                mode=np.array(plan.modes))
    agg = aggregate_metrics(res["metrics"])
    speed_plot(res, cmd, out / "speed.png", f"{sim.robot_name}: criterion-driven selector on {cmd}")
    io.write_json(out / "speed_table.json", table.to_dict())
    if video:
        why = drive_video(res, cmd, sim, out / "selector.mp4")
        if why:
            say(f"no video: {why}")
    io.write_text(out / "controllers.csv", io.csv_text(METRIC_COLUMNS, agg))
    io.write_json(out / "drive.json", {
        "command": str(cmd), "settings": settings, "sim": config_dict(sim), "controllers": agg,
        "runs": res["metrics"], "selector_switches": [
            {"t": k * sim.control_dt, "from": plan.modes[k - 1], "to": plan.modes[k]}
            for k in range(1, len(plan.modes)) if plan.modes[k] != plan.modes[k - 1]],
        "speed_definition": SPEED_DEFINITION,
        "versions": versions(), "git_commit": git_commit(), "status": "complete",
    })
    return out


def controllers_text(agg: list[dict]) -> str:
    lines = [f"{'controller':28s} {'falls':>5s} {'switches':>8s} {'J/m':>7s} {'RMS m/s':>8s} {'speed':>6s} "
             f"{'unreached s':>11s}"]
    for r in agg:
        lines.append(f"{r['controller']:28s} {r['falls']:5d} {r['switches']:8d} {r['energy_per_m_j']:7.1f} "
                     f"{r['tracking_rms_mps']:8.3f} {r['mean_speed_mps']:6.3f} {r['unreached_s']:11.1f}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ the study
def safe_pairs(dc: DriveConfig) -> tuple[set, SimConfig]:
    """The safe pairs of the drive's transitions file, and the SimConfig that switches the
    way they were measured (``style = "blend"``: the file's ``blend_cycles``)."""
    trans = dc.transitions_path
    if dc.transitions is None and not trans.exists():
        raise DriveError(f"no transitions measured: run `cpg-mj transitions` first (looked for {trans}) "
                         "or pass --transitions FILE")
    safe = load_safe_pairs(trans, dc.style)
    sim = dc.sim
    if dc.style == "blend":
        sim = dataclasses.replace(sim, switch_blend_cycles=drive_inputs.blend_cycles(trans, DriveError))
    return safe, sim


def drive_speed_table(dc: DriveConfig, sim: SimConfig, say=None, nthread: int = 0) -> SpeedTable:
    """The drive's speed table: read from :attr:`DriveConfig.speed_table`, else measured."""
    if dc.speed_table is not None:
        st = Path(dc.speed_table)
        st = st / "speed_table.json" if st.is_dir() else st
        table = SpeedTable.from_dict(drive_inputs.read_speed_table(st, DriveError), str(st))
        return drive_inputs.check_criteria(table, f"speed table {st}", DriveError)
    if say is not None:
        say(f"measuring the speed table: {len(dc.modes)} modes x {len(dc.frequencies)} frequencies")
    return speed_table(sim, dc.modes, dc.frequencies, nthread=nthread)


def drive(dc: DriveConfig, say=None, nthread: int = 0) -> dict:
    """The whole drive study of ``dc`` (writes nothing): safe pairs, speed table, then
    :func:`run_drive`.

    Returns:
        :func:`run_drive`'s dict, plus ``table`` (the SpeedTable), ``sim`` (the SimConfig
        run), ``safe`` (the safe pairs) and ``settings`` (what ``drive.json`` records).
    """
    safe, sim = safe_pairs(dc)
    table = drive_speed_table(dc, sim, say, nthread)
    cmd = dc.cmd
    check_reachable(cmd, table)
    res = run_drive(sim, cmd, table, dc.modes, safe, seeds=list(range(dc.seeds)), thresholds=dc.thresholds,
                    dwell_s=dc.dwell_s, hysteresis=dc.hysteresis, max_rate_hz_s=dc.max_rate_hz_s, nthread=nthread)
    settings = {"transitions": str(dc.transitions_path), "style": dc.style, "dwell_s": dc.dwell_s,
                "hysteresis": dc.hysteresis, "max_rate_hz_s": dc.max_rate_hz_s, "thresholds": list(dc.thresholds),
                "seeds": dc.seeds, "safe_pairs": sorted(f"{a}->{b}" for a, b in safe), "config": config_dict(dc)}
    res.update(table=table, sim=sim, safe=safe, settings=settings)
    return res


def selector_text(res: dict, sim: SimConfig) -> str:
    """One line: the selector's first mode and its switches."""
    plan = res["plans"][0]
    sw = [(k * sim.control_dt, plan.modes[k]) for k in range(1, sim.steps) if plan.modes[k] != plan.modes[k - 1]]
    return (f"selector: starts in {plan.modes[0]}, switches " +
            (", ".join(f"to {m} at {t:.2f} s" for t, m in sw) or "never"))


def drive_files(res: dict, cmd, table, sim, out_dir, settings, video: bool = True, say=print) -> list[str]:
    """The files :func:`write_drive` writes (relative paths; the video only when GL works)."""
    return [f"recordings/{name.replace(' ', '_').replace('/', '-')}_seed{rec.seed}.npz" for name, recs in
            res["recordings"].items() for rec in recs] + ["selector_plan.npz", "speed.png", "speed_table.json",
            "controllers.csv", "drive.json"] + (["selector.mp4"] if video and not render.gl_problem() else [])
