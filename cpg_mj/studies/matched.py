"""Matched-speed evaluation: every mode at its own gait, compared at the same speed.

``cpg-mj evaluate --gaits gaits.toml --speeds 0.2,0.4,0.6`` runs each mode at each speed
with the gait the file gives it (:mod:`cpg_mj.studies.gaits`, written by ``cpg-mj tune``
or by hand) on **fresh seeds**: never the seeds the search tuned on (those are refused),
so the winner of a search is not favoured by the noise it was selected on.

Per speed, each mode's cost of transport (mechanical ``|P|``, positive work, electrical)
with its 95% t interval over seeds; the paired difference (seed by seed) of each mode's
CoT to the cheapest eligible mode's, with its interval, and whether it excludes 0.

**Stability is a constraint, not a term**: a mode is *eligible* at a speed when it stays
upright in every seed, its mean speed is within ``speed_tol`` of the target (it really
runs at that speed) and it keeps its heading (``heading_max_deg``). The selection per
speed is the cheapest eligible mode, or the *tie set*: it and every eligible mode whose
paired difference to it does not exclude 0. Modes that are not eligible are never
selected nor tied.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.metrics.confidence import t_interval
from cpg_mj.metrics.physics import SPEED_DEFINITION, G, footfall
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.output.plots import footfall_grid, plt, save_figure
from cpg_mj.output.provenance import config_dict, git_commit, versions
from cpg_mj.output.runfolder import run_folder
from cpg_mj.output.videos import VideoJob, make_videos
from cpg_mj.selection.config import MAX_SEEDS, resolve_modes
from cpg_mj.sim.config import SimConfig
from cpg_mj.studies.gaits import GaitsError, GaitTable, check_robot
from cpg_mj.studies.speedrange import BIOLOGICAL_WALK_TROT_FROUDE
from cpg_mj.studies.tune import Run, measure_runs
from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number

MIN_SEEDS = 5
"""Fewest fresh seeds per mode and speed."""

COT_KEYS = ("cot", "cot_positive", "cot_electrical")

VIDEO_SECONDS = 4.0
"""Each video shows the last this many seconds of its run (seed 0)."""


@dataclasses.dataclass(frozen=True)
class MatchedConfig:
    """A matched-speed evaluation.

    Attributes:
        sim: the physics settings (robot; ``seconds`` the length of each run).
        gaits: the gaits (one per mode and speed).
        speeds: the speeds compared (each must have gaits); empty: every speed of the file.
        modes: the modes compared; empty: every mode the file has at the speeds.
        seeds: seeds ``0 .. seeds - 1`` (at least :data:`MIN_SEEDS`; none may be a tuning seed).
        settle_s: seconds excluded at the start of each run.
        speed_tol: eligible only within this of the target speed (m/s).
        heading_max_deg: eligible only with a heading change at most this (deg).
        criterion: ``"cot"`` (default: the cheapest eligible mode) -- the only one here;
            the weighted score is ``evaluate`` without ``--gaits`` (``--criterion score``).
        batch: simulations per batch.
    """

    sim: SimConfig
    gaits: GaitTable
    speeds: tuple[float, ...] = ()
    modes: tuple = ()
    seeds: int = MIN_SEEDS
    settle_s: float = 2.0
    speed_tol: float = 0.05
    heading_max_deg: float = 20.0
    batch: int = 192

    def __post_init__(self):
        if not isinstance(self.gaits, GaitTable):
            raise ParameterError(f"gaits must be a GaitTable, got {type(self.gaits).__name__}")
        check_robot(self.gaits, self.sim.robot)
        object.__setattr__(self, "seeds", number(self.seeds, "seeds", ge=MIN_SEEDS, le=MAX_SEEDS, integer=True))
        used = sorted(set(self.seed_list) & set(self.gaits.tuning_seeds))
        if used:
            raise GaitsError(f"seeds {', '.join(map(str, used))} were used to tune these gaits: evaluate on "
                             "fresh seeds (fewer seeds, or tune with another tune.seed_base)")
        speeds = tuple(float(number(v, "speeds", gt=0, le=20)) for v in self.speeds) or self.gaits.speeds
        if len(set(speeds)) != len(speeds):
            raise ParameterError("speeds: a speed is given twice")
        object.__setattr__(self, "speeds", speeds)
        modes = (resolve_modes(self.modes, "modes") if self.modes else
                 resolve_modes([m for m in self.gaits.modes], "gaits"))
        object.__setattr__(self, "modes", modes)
        for v in speeds:
            missing = [m.name for m in modes if self.gaits.get(m.name, v) is None]
            if len(missing) == len(modes):
                raise GaitsError(f"gaits: no gait at {v:g} m/s (the file has {', '.join(f'{s:g}' for s in self.gaits.speeds)})")
        object.__setattr__(self, "settle_s", number(self.settle_s, "settle_s", ge=0, lt=self.sim.seconds))
        object.__setattr__(self, "speed_tol", number(self.speed_tol, "speed_tol", gt=0, le=1))
        object.__setattr__(self, "heading_max_deg", number(self.heading_max_deg, "heading_max_deg", gt=0, le=180))
        object.__setattr__(self, "batch", number(self.batch, "batch", ge=1, le=4096, integer=True))

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.seeds))

    def cells(self) -> list[tuple[float, TransitionMatrix]]:
        """The (speed, mode) pairs that have a gait."""
        return [(v, m) for v in self.speeds for m in self.modes if self.gaits.get(m.name, v) is not None]


def _interval(values) -> list[float]:
    mean, hw = t_interval(values)
    return [float(mean), float(hw)]


def cell_row(cfg: MatchedConfig, v: float, mode: TransitionMatrix, meas: list[dict]) -> dict:
    """One mode at one speed over its seeds."""
    g = cfg.gaits.get(mode.name, v)
    up = all(m["upright"] for m in meas)
    speed = [m["speed_mps"] for m in meas]
    row = {"speed_target_mps": v, "mode": mode.name, "upright": up,
           "n_upright": sum(m["upright"] for m in meas), "n": len(meas),
           "speed_mps": _interval(speed),
           "froude": float(np.mean(speed)) ** 2 / (G * cfg.sim.robot.hip_height) if up else math.nan,
           "heading_deg": max(abs(m["heading_deg"]) for m in meas),
           "slip_ratio": _interval([m["slip_ratio"] for m in meas]),
           "footfall_error": _interval([m["footfall_error"] for m in meas]),
           "touchdowns_per_cycle": [float(x) for x in np.mean([m["touchdowns_per_cycle"] for m in meas], axis=0)],
           "duty_factor": [float(x) for x in np.mean([m["duty_factor"] for m in meas], axis=0)],
           "gait": g.as_dict(), "per_seed": {k: [m[k] for m in meas] for k in (*COT_KEYS, "speed_mps")}}
    for k in COT_KEYS:
        row[k] = _interval([m[k] for m in meas]) if up else [math.nan, math.nan]
    on_speed = up and abs(float(np.mean(speed)) - v) <= cfg.speed_tol
    row["on_speed"] = bool(on_speed)
    row["eligible"] = bool(on_speed and row["heading_deg"] <= cfg.heading_max_deg)
    why = []
    if not up:
        why.append(f"fell in {len(meas) - row['n_upright']} of {len(meas)} seeds")
    elif not on_speed:
        why.append(f"ran at {np.mean(speed):.3f} m/s, not within {cfg.speed_tol:g} of {v:g}")
    if up and row["heading_deg"] > cfg.heading_max_deg:
        why.append(f"turned {row['heading_deg']:.0f} deg")
    row["ineligible_because"] = "; ".join(why)
    return row


def select_speed(rows: list[dict]) -> dict:
    """The selection at one speed: the cheapest eligible mode, the paired difference of
    every other eligible mode's CoT to it, and the tie set."""
    ok = [r for r in rows if r["eligible"]]
    if not ok:
        return {"selected": None, "tie": [], "decided": False,
                "why": "no mode is eligible at this speed (each fell, missed the speed or turned)"}
    best = min(ok, key=lambda r: (r["cot"][0], r["mode"]))
    tie = [best["mode"]]
    for r in rows:
        if r is best:
            r["diff_to_best"] = [0.0, 0.0]
            r["excludes_zero"] = False
            continue
        if not r["eligible"]:
            r["diff_to_best"], r["excludes_zero"] = [math.nan, math.nan], None
            continue
        d = np.array(r["per_seed"]["cot"]) - np.array(best["per_seed"]["cot"])
        mean, hw = t_interval(d)
        r["diff_to_best"] = [float(mean), float(hw)]
        r["excludes_zero"] = bool(math.isfinite(hw) and abs(mean) > hw)
        if not r["excludes_zero"]:
            tie.append(r["mode"])
    decided = len(tie) == 1
    why = (f"{best['mode']} is the cheapest eligible mode (CoT {best['cot'][0]:.3f} +- {best['cot'][1]:.3f}); "
           + ("every other eligible mode costs more beyond the 95% interval of the paired difference" if decided
              else f"tie: {', '.join(tie[1:])} cannot be told apart from it (paired 95% interval includes 0)"))
    return {"selected": best["mode"], "tie": tie, "decided": decided, "why": why}


def run_matched(cfg: MatchedConfig, nthread: int = 0) -> dict:
    """Run the matched-speed evaluation (no files written).

    Returns ``{"config": cfg, "speeds": [{"speed_mps", "rows", "selection"}], "recordings":
    {(speed, mode): Recording of the first seed}}``.
    """
    cells = cfg.cells()
    runs, where = [], []
    for v, m in cells:
        g = cfg.gaits.get(m.name, v)
        for s in cfg.seed_list:
            runs.append(Run(m, s, g.mapping, g.frequency_hz, g.stiffness_scale))
            where.append((v, m.name))
    keep = {i for i, r in enumerate(runs) if r.seed == cfg.seed_list[0]}
    meas, recs = measure_runs(cfg.sim, runs, cfg.settle_s, cfg.batch, nthread, keep=keep)
    by: dict = {}
    for w, m in zip(where, meas):
        by.setdefault(w, []).append(m)
    out = []
    for v in cfg.speeds:
        rows = [cell_row(cfg, v, m, by[(v, m.name)]) for vv, m in cells if vv == v]
        sel = select_speed(rows)
        rows.sort(key=lambda r: (not r["eligible"], r["cot"][0] if math.isfinite(r["cot"][0]) else math.inf,
                                 r["mode"]))
        out.append({"speed_mps": v, "rows": rows, "selection": sel})
    recordings = {where[i]: recs[i] for i in sorted(keep)}
    return {"config": cfg, "speeds": out, "recordings": recordings}


def crossing(speeds: list[dict], hip_height: float, a: str = "walk", b: str = "trot") -> dict:
    """Where ``a``'s CoT(v) crosses ``b``'s, from the ``speeds`` entries of a matched
    evaluation (``{"speed_mps", "rows"}``, in memory or read from ``matched.json``).

    The paired difference ``a - b`` (seed by seed, with its 95% interval) at each speed
    both are eligible; a crossing is a sign change of the mean between neighbouring speeds
    (linear interpolation), *resolved* when the intervals on both sides exclude 0.
    Returns ``{"modes", "points": [{"speed_mps", "diff": [mean, hw]}], "crossings":
    [{"speed_mps", "froude", "between_mps", "froude_between", "resolved", "cheaper_below"}],
    "biological_froude"}``.
    """
    pts = []
    for sp in speeds:
        ra = next((r for r in sp["rows"] if r["mode"] == a and r["eligible"]), None)
        rb = next((r for r in sp["rows"] if r["mode"] == b and r["eligible"]), None)
        if ra and rb:
            d = np.array(ra["per_seed"]["cot"]) - np.array(rb["per_seed"]["cot"])
            mean, hw = t_interval(d)
            pts.append({"speed_mps": sp["speed_mps"], "diff": [float(mean), float(hw)]})
    cross = []
    for p0, p1 in zip(pts, pts[1:]):
        m0, m1 = p0["diff"][0], p1["diff"][0]
        if m0 * m1 < 0:
            v = p0["speed_mps"] + (p1["speed_mps"] - p0["speed_mps"]) * m0 / (m0 - m1)
            cross.append({"speed_mps": v, "froude": v * v / (G * hip_height),
                          "between_mps": [p0["speed_mps"], p1["speed_mps"]],
                          "froude_between": [x * x / (G * hip_height) for x in (p0["speed_mps"], p1["speed_mps"])],
                          "resolved": abs(m0) > p0["diff"][1] and abs(m1) > p1["diff"][1],
                          "cheaper_below": a if m0 < 0 else b})
    return {"modes": [a, b], "points": pts, "crossings": cross, "biological_froude": BIOLOGICAL_WALK_TROT_FROUDE}


# ------------------------------------------------------------------------------ files
CSV_COLUMNS = ("speed_target_mps", "mode", "eligible", "selected", "tied", "upright", "speed_mps", "speed_ci95",
               "cot", "cot_ci95", "cot_positive", "cot_positive_ci95", "cot_electrical", "cot_electrical_ci95",
               "diff_to_best", "diff_ci95", "excludes_zero", "slip_ratio", "footfall_error", "froude",
               "heading_deg", "frequency_hz", "hip_amplitude", "knee_lift", "duty_factor", "ineligible_because")


def csv_rows(res: dict) -> list[dict]:
    out = []
    for sp in res["speeds"]:
        sel = sp["selection"]
        for r in sp["rows"]:
            g = r["gait"]
            out.append({"speed_target_mps": sp["speed_mps"], "mode": r["mode"], "eligible": r["eligible"],
                        "selected": r["mode"] == sel["selected"], "tied": r["mode"] in sel["tie"],
                        "upright": r["upright"], "speed_mps": r["speed_mps"][0], "speed_ci95": r["speed_mps"][1],
                        **{k2: r[k][i] for k in COT_KEYS for i, k2 in enumerate((k, f"{k}_ci95"))},
                        "diff_to_best": r.get("diff_to_best", [math.nan])[0],
                        "diff_ci95": r.get("diff_to_best", [math.nan, math.nan])[1],
                        "excludes_zero": r.get("excludes_zero"), "slip_ratio": r["slip_ratio"][0],
                        "footfall_error": r["footfall_error"][0], "froude": r["froude"],
                        "heading_deg": r["heading_deg"], "frequency_hz": g["frequency_hz"],
                        "hip_amplitude": g["hip_amplitude"], "knee_lift": g["knee_lift"],
                        "duty_factor": g["duty_factor"], "ineligible_because": r["ineligible_because"]})
    return out


def table_text(res: dict) -> str:
    """Per speed: every mode's CoT with its interval, the paired difference to the
    cheapest eligible mode, and the selection."""
    cfg = res["config"]
    lines = []
    for sp in res["speeds"]:
        sel = sp["selection"]
        lines += [f"### {sp['speed_mps']:g} m/s", "",
                  "| mode | CoT | positive | electrical | speed m/s | minus cheapest | slip | footfall err | eligible |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sp["rows"]:
            d = r.get("diff_to_best", [math.nan, math.nan])
            mark = " (selected)" if r["mode"] == sel["selected"] else (" (tie)" if r["mode"] in sel["tie"] else "")
            diff = ("0" if r["mode"] == sel["selected"] else
                    (f"{d[0]:+.3f} +- {d[1]:.3f}{' *' if r.get('excludes_zero') else ''}" if math.isfinite(d[0])
                     else "-"))
            cot = f"{r['cot'][0]:.3f} +- {r['cot'][1]:.3f}" if math.isfinite(r["cot"][0]) else "-"
            lines.append(
                f"| {r['mode']}{mark} | {cot} | " + " | ".join(
                    f"{r[k][0]:.3f} +- {r[k][1]:.3f}" if math.isfinite(r[k][0]) else "-"
                    for k in ("cot_positive", "cot_electrical", "speed_mps"))
                + f" | {diff} | {r['slip_ratio'][0]:.3f} | {r['footfall_error'][0]:.3f} | "
                + ("yes" if r["eligible"] else f"no: {r['ineligible_because']}") + " |")
        lines += ["", f"Selected: {sel['why']}." if sel["selected"] else f"Selected: none: {sel['why']}.", ""]
    lines.append(f"CoT: mean +- 95% t interval over seeds {cfg.seed_list[0]}..{cfg.seed_list[-1]} (fresh: not the "
                 f"tuning seeds); minus cheapest: paired by seed, * = the interval excludes 0. Eligible: upright in "
                 f"every seed, mean speed within {cfg.speed_tol:g} m/s of the target, heading change <= "
                 f"{cfg.heading_max_deg:g} deg.")
    return "\n".join(lines) + "\n"


def cot_speed_figure(res: dict, path) -> None:
    """CoT against speed per mode, with 95% intervals; eligible points filled."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    modes = [m.name for m in res["config"].modes]
    for name in modes:
        pts = [(sp["speed_mps"], r) for sp in res["speeds"] for r in sp["rows"] if r["mode"] == name]
        ok = [(v, r) for v, r in pts if math.isfinite(r["cot"][0])]
        if not ok:
            continue
        xs = [r["speed_mps"][0] for _, r in ok]
        line = ax.errorbar(xs, [r["cot"][0] for _, r in ok], yerr=[r["cot"][1] for _, r in ok], capsize=3,
                           marker="o", ms=4, lw=1.2, label=name)
        bad = [(x, r) for x, (_, r) in zip(xs, ok) if not r["eligible"]]
        if bad:
            c = line[0].get_color()
            ax.plot([x for x, _ in bad], [r["cot"][0] for _, r in bad], "o", color=c, mfc="white", mec=c, ms=7,
                    zorder=3)
    ax.set_xlabel("measured speed (m/s)")
    ax.set_ylabel("cost of transport (|P|)")
    ax.set_title(f"{res['config'].sim.robot_name}: CoT at matched speeds (open: not eligible)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def matched_files(res: dict, out_dir=None, video: bool = False) -> list[str]:
    names = ["matched.json", "matched.csv", "matched.md", "cot_speed.png", "summary.txt"]
    names += [f"plots/footfalls_{sp['speed_mps']:g}.png" for sp in res["speeds"]]
    if video:
        names += [f"videos/{m}_{v:g}.mp4" for v, m in video_cells(res)]
    return names


def video_cells(res: dict) -> list[tuple[float, str]]:
    """The runs filmed: at each speed, the selected mode and walk."""
    out = []
    for sp in res["speeds"]:
        for m in dict.fromkeys([sp["selection"]["selected"], "walk"]):
            if m is not None and (sp["speed_mps"], m) in res["recordings"]:
                out.append((sp["speed_mps"], m))
    return out


@run_folder("matched", matched_files)
def write_matched(res: dict, out_dir, video: bool = False):
    """Write the evaluation's run folder: matched.json (settings, every row with per-seed
    values), matched.csv, matched.md (the tables), cot_speed.png, a footfall diagram per
    speed, summary.txt; with ``video``, short videos (the last :data:`VIDEO_SECONDS`) of the
    selected mode and of walk per speed."""
    cfg = res["config"]
    out = io.ensure_dir(out_dir)
    io.ensure_dir(out / "plots")
    doc = {"robot": cfg.sim.robot_name, "hip_height_m": cfg.sim.robot.hip_height, "sim": config_dict(cfg.sim), "seeds": cfg.seed_list,
           "tuning_seeds": list(cfg.gaits.tuning_seeds), "speed_tol_mps": cfg.speed_tol,
           "heading_max_deg": cfg.heading_max_deg, "criterion": "cot (stability a constraint)",
           "speed_definition": SPEED_DEFINITION,
           "versions": versions(), "git_commit": git_commit(),
           "speeds": [{"speed_mps": sp["speed_mps"], "selection": sp["selection"], "rows": sp["rows"]}
                      for sp in res["speeds"]], "walk_trot": crossing(res["speeds"], cfg.sim.robot.hip_height)}
    io.write_json(out / "matched.json", doc)
    io.write_text(out / "matched.csv", io.csv_text(CSV_COLUMNS, csv_rows(res)))
    io.write_text(out / "matched.md", table_text(res))
    io.write_text(out / "summary.txt", table_text(res))
    cot_speed_figure(res, out / "cot_speed.png")
    t1 = cfg.sim.seconds
    t0 = max(cfg.settle_s, t1 - 3.0)
    for sp in res["speeds"]:
        iv = {f"{r['mode']} {r['gait']['frequency_hz']:.2f} Hz": footfall(res["recordings"][(sp["speed_mps"], r["mode"])],
                                                                         cfg.settle_s)
              for r in sp["rows"]}
        footfall_grid(iv, out / "plots" / f"footfalls_{sp['speed_mps']:g}.png", t0, t1,
                      f"{cfg.sim.robot_name} at {sp['speed_mps']:g} m/s, each mode with its own gait (seed "
                      f"{cfg.seed_list[0]})")
    if video:
        io.ensure_dir(out / "videos")
        jobs = []
        for v, m in video_cells(res):
            rec = res["recordings"][(v, m)]
            t = np.asarray(rec["t"])
            w = t >= max(cfg.settle_s, t[-1] - VIDEO_SECONDS)  # the last seconds: a short clip
            jobs.append(VideoJob(cfg.sim.robot, f"{m} {v:g} m/s", t[w], np.asarray(rec["qpos"])[w],
                                 str(out / "videos" / f"{m}_{v:g}.mp4"), settle_s=float(t[w][0])))
        make_videos(jobs)
    return out
