"""Tuned gaits: for each mode and target speed, the gait of least cost of transport.

``cpg-mj tune`` searches, for every mode and every target speed, the gait parameters of
:data:`~cpg_mj.studies.tune_config.PARAM_BOUNDS` (hip amplitude, knee lift, duty factor,
gait frequency, optionally the servos' stiffness) with CMA-ES (the ``cma`` package), to

    minimise the mean cost of transport over the candidate's seeds, subject to
    upright in every seed, |mean speed - target| <= speed_tol,
    |heading change| <= heading_max_deg in every seed, mean slip ratio <= slip_max.

The constraints enter as penalties (:func:`objective`): a candidate that falls costs more
than any that stays up, and every violation adds in proportion to its size, so the search
is led back to the feasible set. The gait found is the feasible candidate of least CoT
among all evaluated (or, when none is feasible, the least penalised, marked
``feasible = false``).

A search of a single parameter (``--params frequency_hz``: a shared mapping whose
frequency is set to reach each speed) is a deterministic line search instead
(:class:`LineSearch`: CMA-ES needs two dimensions or more).

One search per (mode, speed), each with its own random stream (``seed``, mode, speed):
a mode's gait never depends on which other modes or speeds are in the study. The
searches advance in lockstep, one generation at a time; a generation's candidates x seeds
of every search run together in batches of :class:`mujoco.batch.Batch` (or, given a
``map_tasks``, one task per search's population: a Dask cluster, :mod:`cpg_mj.scale`).

The starting gait is the robot's mapping at a frequency scaled from a pilot run (each
mode at the configured frequency) so that its speed is near the target.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time

import numpy as np

from cpg_mj.metrics.measures import compute_metrics
from cpg_mj.metrics.slip import run_slip_ratio
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.output.plots import plt, save_figure
from cpg_mj.output.provenance import config_dict, git_commit, versions
from cpg_mj.output.runfolder import run_folder
from cpg_mj.robots.legs import LegMapping
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies.gaits import Gait, GaitTable, servo_model, write_gaits
from cpg_mj.studies.tune_config import PARAM_BOUNDS, TuneConfig
from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError

FELL_PENALTY = 20.0
"""Objective of a candidate that fell in every seed is ``FELL_PENALTY`` + ...: above any
CoT a standing gait reaches here (CoT is clipped to :data:`COT_CAP`)."""

FREQUENCY_CEILING_HZ = PARAM_BOUNDS["frequency_hz"][1]
"""Every candidate's network runs with the RK4 step of this frequency (or of the fastest
gait of the runs measured together, if faster): the same for all, whatever the batch."""

COT_CAP = 10.0
SPEED_WEIGHT = 10.0
"""Penalty per unit of relative speed error beyond the tolerance."""


@dataclasses.dataclass(frozen=True)
class Run:
    """One simulation of a candidate gait: what :func:`run_batch` needs."""

    mode: TransitionMatrix
    seed: int
    mapping: LegMapping
    frequency_hz: float
    stiffness_scale: float = 1.0


def measure_runs(sim: SimConfig, runs, settle_s: float, batch: int = 192, nthread: int = 0, keep=None):
    """Simulate ``runs`` (in batches of ``batch``) and measure each: ``upright``,
    ``speed_mps``, ``cot``, ``cot_positive``, ``cot_electrical``, ``heading_deg``,
    ``slip_ratio``, ``footfall_error``, ``touchdowns_per_cycle``, ``fell_at``.

    The numbers of a run do not depend on the batch it ran in. With ``keep`` (a set of
    run indices) returns ``(measures, {index: Recording})``.
    """
    robot = sim.robot
    kin = robot.load_model()
    out, kept = [], {}
    runs = list(runs)
    # the network's RK4 step count per control step is set by the batch's fastest gait: fix
    # it (and the settling) by one ceiling, so that a run's numbers never depend on its batch
    ceiling = max([FREQUENCY_CEILING_HZ] + [r.frequency_hz for r in runs])
    sim = dataclasses.replace(sim, frequency_hz=ceiling)
    for lo in range(0, len(runs), batch):
        chunk = runs[lo:lo + batch]
        scaled = any(r.stiffness_scale != 1.0 for r in chunk)
        models = [servo_model(robot, r.stiffness_scale, kin) for r in chunk] if scaled else None
        recs = simulate(sim, [r.mode for r in chunk], [r.seed for r in chunk], nthread=nthread,
                        frequencies=[[(0, r.frequency_hz)] for r in chunk], models=models,
                        mappings=[r.mapping for r in chunk])
        for i, (r, rec) in enumerate(zip(chunk, recs), start=lo):
            rec = dataclasses.replace(rec, frequency_hz=r.frequency_hz)
            out.append(run_measures(rec, r.mode, robot, kin, settle_s))
            if keep is not None and i in keep:
                kept[i] = rec
    return out if keep is None else (out, kept)


def run_measures(rec, mode: TransitionMatrix, robot, kin, settle_s: float) -> dict:
    """The measures of one recorded run (see :func:`measure_runs`)."""
    m = compute_metrics(rec, intended_lags=mode.intended_lags, standing_height=robot.standing_height,
                        hip_height=robot.hip_height, settle=settle_s, motor=robot.motor)
    slip = run_slip_ratio(kin, robot, rec, settle_s) if m.upright else math.nan
    return {"upright": bool(m.upright), "speed_mps": float(m.forward_speed_mps), "cot": float(m.cot),
            "cot_positive": float(m.cot_positive), "cot_electrical": float(m.cot_electrical),
            "heading_deg": float(m.heading_change_deg), "slip_ratio": float(slip),
            "footfall_error": float(m.footfall_error_cycles),
            "touchdowns_per_cycle": [float(x) for x in m.touchdowns_per_cycle],
            "duty_factor": [float(x) for x in m.duty_factor], "froude": float(m.froude),
            "fell_at": m.fell_at, "fall_reason": m.fall_reason}


def summarise(measures: list[dict], target: float, tc: TuneConfig) -> dict:
    """A candidate's result over its seeds: the means, the constraints, the objective."""
    n = len(measures)
    up = [m for m in measures if m["upright"]]
    fell = 1.0 - len(up) / n

    def mean(key, rows=measures):
        vals = [m[key] for m in rows]
        return float(np.mean(vals)) if vals and all(math.isfinite(v) for v in vals) else math.nan

    s = {"n": n, "fell_fraction": fell, "speed_mps": mean("speed_mps"), "cot": mean("cot"),
         "cot_positive": mean("cot_positive"), "cot_electrical": mean("cot_electrical"),
         "slip_ratio": mean("slip_ratio"), "footfall_error": mean("footfall_error"),
         "heading_deg": max((abs(m["heading_deg"]) for m in measures), default=math.nan)}
    s["on_speed"] = bool(math.isfinite(s["speed_mps"]) and abs(s["speed_mps"] - target) <= tc.speed_tol)
    s["feasible"] = bool(fell == 0 and s["on_speed"] and s["heading_deg"] <= tc.heading_max_deg
                         and math.isfinite(s["cot"]) and math.isfinite(s["slip_ratio"])
                         and s["slip_ratio"] <= tc.slip_max)
    s["objective"] = objective(s, target, tc)
    return s


def objective(s: dict, target: float, tc: TuneConfig) -> float:
    """What CMA-ES minimises: CoT (capped at :data:`COT_CAP`) plus a penalty per violated
    constraint in proportion to its size; a fall adds :data:`FELL_PENALTY` and more the
    more seeds fell."""
    if s["fell_fraction"] > 0:
        return FELL_PENALTY + 10.0 * s["fell_fraction"]
    v = s["speed_mps"] if math.isfinite(s["speed_mps"]) else 0.0
    cot = min(s["cot"], COT_CAP) if math.isfinite(s["cot"]) else COT_CAP
    pen = SPEED_WEIGHT * max(0.0, abs(v - target) - tc.speed_tol) / target
    pen += 2.0 * max(0.0, s["heading_deg"] - tc.heading_max_deg) / tc.heading_max_deg
    slip = s["slip_ratio"] if math.isfinite(s["slip_ratio"]) else 1.0
    pen += 5.0 * max(0.0, slip - tc.slip_max) / tc.slip_max
    return float(cot + pen)


# ------------------------------------------------------------------------------ parameters
def start_values(tc: TuneConfig, frequency_hz: float) -> dict[str, float]:
    """The starting gait's value of every searchable parameter."""
    m = tc.sim.mapping
    return {"hip_amplitude": m.hip_amplitude, "knee_lift": m.knee_lift, "duty_factor": m.duty_factor,
            "frequency_hz": frequency_hz, "stiffness_scale": 1.0}


def to_unit(tc: TuneConfig, values: dict) -> np.ndarray:
    """The searched parameters of ``values`` scaled to [0, 1] in their box."""
    out = []
    for p in tc.params:
        lo, hi = tc.box(p)
        out.append(min(1.0, max(0.0, (values[p] - lo) / (hi - lo))))
    return np.array(out)


def from_unit(tc: TuneConfig, x, start: dict) -> dict:
    """All gait parameters: the searched ones from ``x`` in [0, 1], the others from ``start``."""
    values = dict(start)
    for p, u in zip(tc.params, np.clip(np.asarray(x, dtype=float), 0.0, 1.0)):
        lo, hi = tc.box(p)
        values[p] = float(lo + u * (hi - lo))
    return values


def gait_of(tc: TuneConfig, mode: TransitionMatrix, speed: float, values: dict, found=None) -> Gait:
    mapping = dataclasses.replace(tc.sim.mapping, hip_amplitude=values["hip_amplitude"],
                                  knee_lift=values["knee_lift"], duty_factor=values["duty_factor"])
    return Gait(mode=mode.name, speed_mps=speed, mapping=mapping, frequency_hz=values["frequency_hz"],
                stiffness_scale=values["stiffness_scale"], found=dict(found or {}))


def stream_seed(tc: TuneConfig, mode: TransitionMatrix, speed: float) -> int:
    """The seed of one search's random numbers: from ``tc.seed``, the mode's matrix and the
    speed only (not from which other searches are in the study)."""
    text = f"{tc.seed}|{','.join(map(str, mode.flat))}|{speed!r}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


# ------------------------------------------------------------------------------ the search
@dataclasses.dataclass
class Search:
    """One (mode, speed) search: its CMA-ES, its evaluations, its best feasible gait."""

    mode: TransitionMatrix
    speed: float
    start: dict
    es: object
    history: list = dataclasses.field(default_factory=list)
    best: dict | None = None

    def consider(self, values: dict, s: dict, generation: int) -> None:
        entry = {"generation": generation, "values": values, **s}
        self.history.append(entry)
        key = (0 if s["feasible"] else 1, s["cot"] if s["feasible"] else s["objective"])
        if self.best is None or key < self.best["_key"]:
            self.best = {**entry, "_key": key}


class LineSearch:
    """The search of one parameter (CMA-ES needs two or more): ``popsize`` points evenly
    over the box, then each generation ``popsize`` points evenly over a window around the
    best so far, the window shrinking by ``2 / (popsize - 1)`` each time. The same
    ``ask`` / ``tell`` as CMA-ES; deterministic."""

    def __init__(self, popsize: int):
        self.n, self.width, self.centre = popsize, 1.0, 0.5
        self.best = (math.inf, 0.5)

    def ask(self) -> list[np.ndarray]:
        lo = min(max(self.centre - self.width / 2, 0.0), 1.0 - self.width)
        return [np.array([x]) for x in np.linspace(lo, lo + self.width, self.n)]

    def tell(self, xs, fs) -> None:
        for x, f in zip(xs, fs):
            if f < self.best[0]:
                self.best = (float(f), float(np.asarray(x)[0]))
        self.centre = self.best[1]
        self.width = min(1.0, self.width * 2.0 / (self.n - 1))


def _new_search(tc: TuneConfig, mode: TransitionMatrix, speed: float, start: dict) -> Search:
    import cma  # a dependency of the package, imported where it is used

    if len(tc.params) == 1:
        return Search(mode=mode, speed=speed, start=start, es=LineSearch(tc.popsize))

    rng = np.random.default_rng(stream_seed(tc, mode, speed))
    opts = {"popsize": tc.popsize, "bounds": [0.0, 1.0], "verbose": -9, "seed": int(rng.integers(1, 2**31 - 1)),
            "randn": lambda *shape: rng.standard_normal(shape), "maxfevals": tc.budget, "tolfun": 0.0,
            "tolflatfitness": 10**9, "tolx": 0.0, "tolfunhist": 0.0, "tolstagnation": 10**9}
    es = cma.CMAEvolutionStrategy(list(to_unit(tc, start)), tc.sigma0, opts)
    return Search(mode=mode, speed=speed, start=start, es=es)


def pilot(tc: TuneConfig, nthread: int = 0) -> dict[str, float]:
    """Each mode's speed with the starting gait at ``sim.frequency_hz`` (first tuning seed)."""
    f0 = tc.sim.frequency_hz
    runs = [Run(m, tc.seed_base, tc.sim.mapping, f0) for m in tc.modes]
    meas = measure_runs(tc.run_config(), runs, tc.settle_s, tc.batch, nthread)
    return {m.name: (r["speed_mps"] if r["upright"] and math.isfinite(r["speed_mps"]) else math.nan)
            for m, r in zip(tc.modes, meas)}


def start_frequency(tc: TuneConfig, v0: float, target: float) -> float:
    """The pilot's frequency scaled so that the speed is near ``target`` (speed roughly
    proportional to frequency), within the frequency box."""
    f0 = tc.sim.frequency_hz
    lo, hi = PARAM_BOUNDS["frequency_hz"]
    if not (math.isfinite(v0) and v0 > 0.05):
        return float(min(hi, max(lo, f0)))
    return float(min(hi, max(lo, f0 * target / v0)))


def population_task(sim: SimConfig, runs, settle_s: float, batch: int, nthread: int = 0) -> list[dict]:
    """One population's runs measured: the unit of work sent to a worker."""
    return measure_runs(sim, runs, settle_s, batch, nthread)


def _evaluate_generation(tc, searches, asked, map_tasks, nthread):
    """The measures of every candidate x seed of one generation, per search."""
    sim = tc.run_config()
    per = []
    for s, xs in zip(searches, asked):
        runs = []
        for values in xs:
            g = gait_of(tc, s.mode, s.speed, values)
            runs += [Run(s.mode, seed, g.mapping, g.frequency_hz, g.stiffness_scale) for seed in tc.seed_list]
        per.append(runs)
    if map_tasks is not None:
        return map_tasks(population_task, [(sim, runs, tc.settle_s, tc.batch) for runs in per])
    flat = measure_runs(sim, [r for runs in per for r in runs], tc.settle_s, tc.batch, nthread)
    out, i = [], 0
    for runs in per:
        out.append(flat[i:i + len(runs)])
        i += len(runs)
    return out


def run_tune(tc: TuneConfig, progress=None, nthread: int = 0, map_tasks=None) -> dict:
    """Run the searches of ``tc`` (see the module docstring).

    Args:
        tc: the search.
        progress: optional ``progress(done_generations, generations)``.
        nthread: batch threads (0: all cores).
        map_tasks: optional ``map_tasks(fn, list of argument tuples) -> list of results``
            (in order) to run each population elsewhere; ``None``: here.

    Returns:
        ``{"config": tc, "gaits": GaitTable, "searches": [...], "pilot": {...}, "wall_s": ...}``;
        each search is ``{"mode", "speed_mps", "best": {...}, "history": [...]}``.
    """
    if not isinstance(tc, TuneConfig):
        raise ParameterError(f"the search needs a TuneConfig, got {type(tc).__name__}")
    t0 = time.time()
    v0 = pilot(tc, nthread)
    searches = []
    for m in tc.modes:
        for v in tc.speeds:
            start = start_values(tc, start_frequency(tc, v0[m.name], v))
            searches.append(_new_search(tc, m, v, start))
    for gen in range(tc.generations):
        asked = []
        for s in searches:
            X = s.es.ask()
            if gen == 0 and not isinstance(s.es, LineSearch):  # the starting gait is one of the candidates
                X[0] = np.asarray(to_unit(tc, s.start), dtype=float)
            asked.append([from_unit(tc, x, s.start) for x in X])
            s._X = X
        results = _evaluate_generation(tc, searches, asked, map_tasks, nthread)
        n = tc.seeds
        for s, xs, meas in zip(searches, asked, results):
            sums = [summarise(meas[i * n:(i + 1) * n], s.speed, tc) for i in range(len(xs))]
            for values, sm in zip(xs, sums):
                s.consider(values, sm, gen)
            s.es.tell(s._X, [sm["objective"] for sm in sums])
            del s._X
        if progress is not None:
            progress(gen + 1, tc.generations)
    gaits = []
    out = []
    for s in searches:
        b = {k: v for k, v in s.best.items() if k != "_key"}
        found = {k: b[k] for k in ("cot", "cot_positive", "cot_electrical", "speed_mps", "slip_ratio",
                                   "heading_deg", "footfall_error", "fell_fraction", "feasible", "objective")}
        found["evaluations"] = len(s.history)
        found["generation"] = b["generation"]
        gaits.append(gait_of(tc, s.mode, s.speed, b["values"], found))
        out.append({"mode": s.mode.name, "speed_mps": s.speed, "best": b, "history": s.history})
    table = GaitTable(robot=tc.sim.robot_name, gaits=tuple(gaits), tune=tune_meta(tc))
    return {"config": tc, "gaits": table, "searches": out, "pilot": v0, "wall_s": time.time() - t0}


def tune_meta(tc: TuneConfig) -> dict:
    """The ``[tune]`` table of gaits.toml: the settings a reader needs to judge the gaits."""
    return {"optimiser": "CMA-ES (cma)" if len(tc.params) > 1 else "line search", "budget": tc.budget, "popsize": tc.popsize,
            "generations": tc.generations, "seeds": tc.seed_list, "params": list(tc.params),
            "speed_tol_mps": tc.speed_tol, "heading_max_deg": tc.heading_max_deg, "slip_max": tc.slip_max,
            "run_s": tc.run_s, "settle_s": tc.settle_s, "sigma0": tc.sigma0, "seed": tc.seed,
            "shape": tc.sim.mapping.shape, "duty_min": tc.duty_min}


# ------------------------------------------------------------------------------ files
TUNE_FILES = ("gaits.toml", "tune.json", "tune.csv", "history.csv", "table.md", "convergence.png", "summary.txt")
"""The files :func:`write_tune` writes."""

TABLE_COLUMNS = ("mode", "speed_mps", "feasible", "cot", "cot_positive", "cot_electrical", "speed_found_mps",
                 "slip_ratio", "footfall_error", "heading_deg", "frequency_hz", "hip_amplitude", "knee_lift",
                 "duty_factor", "stiffness_scale", "evaluations")


def table_rows(res: dict) -> list[dict]:
    """One row per (mode, speed): the gait found and what it measured on the tuning seeds."""
    rows = []
    for g in res["gaits"].gaits:
        f = g.found
        rows.append({"mode": g.mode, "speed_mps": g.speed_mps, "feasible": f["feasible"], "cot": f["cot"],
                     "cot_positive": f["cot_positive"], "cot_electrical": f["cot_electrical"],
                     "speed_found_mps": f["speed_mps"], "slip_ratio": f["slip_ratio"],
                     "footfall_error": f["footfall_error"], "heading_deg": f["heading_deg"],
                     "frequency_hz": g.frequency_hz, "hip_amplitude": g.mapping.hip_amplitude,
                     "knee_lift": g.mapping.knee_lift, "duty_factor": g.mapping.duty_factor,
                     "stiffness_scale": g.stiffness_scale, "evaluations": f["evaluations"]})
    return rows


HISTORY_COLUMNS = ("mode", "speed_mps", "evaluation", "generation", *PARAM_BOUNDS, "objective", "feasible",
                   "fell_fraction", "speed_found_mps", "cot", "slip_ratio", "heading_deg")


def history_rows(res: dict) -> list[dict]:
    """Every evaluation of every search, in order."""
    rows = []
    for s in res["searches"]:
        for i, h in enumerate(s["history"]):
            rows.append({"mode": s["mode"], "speed_mps": s["speed_mps"], "evaluation": i + 1,
                         "generation": h["generation"], **h["values"], "objective": h["objective"],
                         "feasible": h["feasible"], "fell_fraction": h["fell_fraction"],
                         "speed_found_mps": h["speed_mps"], "cot": h["cot"], "slip_ratio": h["slip_ratio"],
                         "heading_deg": h["heading_deg"]})
    return rows


def table_text(res: dict) -> str:
    """The gaits found as a Markdown table (CoT on the tuning seeds)."""
    tc = res["config"]
    lines = ["| mode | speed m/s | CoT | found m/s | slip | f Hz | hip rad | knee rad | duty | feasible |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table_rows(res):
        lines.append(f"| {r['mode']} | {r['speed_mps']:g} | {r['cot']:.3f} | {r['speed_found_mps']:.3f} | "
                     f"{r['slip_ratio']:.3f} | {r['frequency_hz']:.2f} | {r['hip_amplitude']:.3f} | "
                     f"{r['knee_lift']:.3f} | {r['duty_factor']:.2f} | {'yes' if r['feasible'] else 'no'} |")
    lines += ["", f"{tune_meta(tc)['optimiser']}, {tc.budget} evaluations per mode and speed ({tc.generations} generations of "
              f"{tc.popsize}), each on seeds {', '.join(map(str, tc.seed_list))}, {tc.run_s:g} s runs; feasible: "
              f"upright in every seed, |speed - target| <= {tc.speed_tol:g} m/s, heading change <= "
              f"{tc.heading_max_deg:g} deg, slip ratio <= {tc.slip_max:g}."]
    return "\n".join(lines) + "\n"


def convergence_figure(res: dict, path) -> None:
    """Best feasible CoT so far against evaluations, one panel per speed, a line per mode."""
    tc = res["config"]
    # at least 6.5 in wide, so that one speed's panel still holds the title and the legend
    fig, axes = plt.subplots(1, len(tc.speeds), figsize=(max(6.5, 4.2 * len(tc.speeds)), 3.4), squeeze=False)
    for ax, v in zip(axes[0], tc.speeds):
        found = False
        for s in res["searches"]:
            if s["speed_mps"] != v:
                continue
            best, ys = math.inf, []
            for h in s["history"]:
                if h["feasible"]:
                    best = min(best, h["cot"])
                ys.append(best if math.isfinite(best) else math.nan)
            found = found or math.isfinite(best)
            ax.plot(np.arange(1, len(ys) + 1), ys, lw=1.2, label=s["mode"])
        if not found:  # an empty panel would show axes around nothing
            ax.text(0.5, 0.5, "no feasible gait found", transform=ax.transAxes, ha="center", va="center")
            ax.set_yticks([])
            ax.set_xlim(1, max(2, tc.budget))
        ax.set_title(f"{v:g} m/s", fontsize=10)
        ax.set_xlabel("evaluations")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("best feasible CoT so far")
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"{tc.sim.robot_name}: gait search ({tune_meta(tc)['optimiser']}, {tc.budget} evaluations per mode "
                 "and speed)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def summary_text(res: dict) -> str:
    tc = res["config"]
    n_ok = sum(1 for g in res["gaits"].gaits if g.found["feasible"])
    return (f"tune: {tc.sim.robot_name}, {len(tc.modes)} modes x {len(tc.speeds)} speeds, {tc.n_runs} runs in "
            f"{res['wall_s']:.0f} s; {n_ok} of {len(res['gaits'].gaits)} gaits feasible\n" + table_text(res))


@run_folder("tune", lambda res, out_dir: TUNE_FILES)
def write_tune(res: dict, out_dir):
    """Write a search's run folder: gaits.toml, tune.json (settings, the best of each
    search), tune.csv and table.md (the gaits found), history.csv (every evaluation),
    convergence.png, summary.txt."""
    tc = res["config"]
    out = io.ensure_dir(out_dir)
    write_gaits(out / "gaits.toml", res["gaits"], header=f"gaits of {tc.sim.robot_name} found by cpg-mj tune "
                "(CoT etc. under [gait.found] measured on the tuning seeds)")
    io.write_text(out / "tune.csv", io.csv_text(TABLE_COLUMNS, table_rows(res)))
    io.write_text(out / "table.md", table_text(res))
    io.write_text(out / "summary.txt", summary_text(res))
    convergence_figure(res, out / "convergence.png")
    doc = {"robot": tc.sim.robot_name, "config": config_dict(tc), "pilot_speed_mps": res["pilot"],
           "versions": versions(), "git_commit": git_commit(), "wall_s": res["wall_s"],
           "searches": [{"mode": s["mode"], "speed_mps": s["speed_mps"], "best": s["best"],
                         "evaluations": len(s["history"])} for s in res["searches"]]}
    io.write_json(out / "tune.json", doc)
    io.write_text(out / "history.csv", io.csv_text(HISTORY_COLUMNS, history_rows(res)))
    return out
