"""Write the generated parts of README.md and docs/*.md from the stored runs in docs/results/.

A page marks each generated block with a pair of comments::

    <!-- generated:NAME -->
    ... written by this script, never by hand ...
    <!-- end:NAME -->

NAME is one of :data:`BLOCKS`. A result table is built from the stored run folder it
names (``docs/results/<run>/``: the run's ``manifest.json`` and its JSON result files) and
is followed by one line giving the command, the run's parameters, its commit, package
versions, date and machine. A block whose run is not stored says how to make and store it.

    python experiments/make_docs.py                       # rewrite every generated block
    python experiments/make_docs.py --check               # exit 1 naming each stale page, else 0
    python experiments/make_docs.py --store DIR NAME      # copy a fresh run folder into docs/results/NAME
    python experiments/make_docs.py --store DIR bench --command "cpg-mj bench --json"
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
if (ROOT / "cpg_mj").is_dir() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # document the package of this checkout, not another install

from cpg_mj.scale.study_times import spread  # noqa: E402
from cpg_mj.util import io  # noqa: E402

RESULTS = Path("docs") / "results"
"""Stored runs, relative to the repository root."""
PAGES = ("README.md", "docs/*.md")
"""The pages that may hold generated blocks."""
STORE_LIMIT_BYTES = 2_000_000
"""A stored run larger than this is refused (the docs hold numbers, not recordings)."""

_BLOCK = re.compile(r"(<!-- generated:(?P<name>[\w.-]+) -->\n)(?P<body>.*?)(<!-- end:(?P=name) -->)", re.S)
_OPEN = re.compile(r"<!-- generated:([\w.-]+) -->")


class DocsError(Exception):
    """A page or a stored run that the generator cannot use."""


# ----------------------------------------------------------------------------- stored runs
@dataclass
class Run:
    """A stored run folder: its manifest and its JSON files, read on demand."""

    name: str
    path: Path

    @property
    def manifest(self) -> dict:
        return self.json("manifest.json")

    def json(self, file: str):
        p = self.path / file
        try:
            return io.decode_non_finite(json.loads(p.read_text()))
        except (OSError, ValueError) as e:
            raise DocsError(f"{p}: unreadable ({e})") from None

    def has(self, file: str) -> bool:
        return (self.path / file).is_file()


def command_text(cmd) -> str:
    """The run's command as a user types it: ``cpg-mj ...``, without ``--out``."""
    if isinstance(cmd, str):
        words = cmd.split()
    else:
        words = [str(w) for w in cmd]
    if words and (words[0].endswith("__main__.py") or Path(words[0]).name == "cpg-mj"):
        words = ["cpg-mj"] + words[1:]
    out, skip = [], False
    for w in words:
        if skip:
            skip = False
            continue
        if w == "--out":
            skip = True
            continue
        if w.startswith("--out="):
            continue
        out.append(w)
    return " ".join(out)


def _machine_text(m) -> str:
    if not isinstance(m, dict):
        return "machine not recorded"
    return f"{m.get('cpu') or 'unknown CPU'}, {m.get('cores', '?')} cores, {m.get('system', '')}".rstrip(", ")


def _versions_text(v) -> str:
    if not isinstance(v, dict):
        return "versions not recorded"
    names = (("cpg_mj", "cpg_mj"), ("mujoco", "MuJoCo"), ("numpy", "numpy"), ("python", "Python"))
    return ", ".join(f"{label} {v[k]}" for k, label in names if k in v)


def provenance(run: Run, params: str = "") -> str:
    """The line under a table: command, parameters, commit, versions, date, machine."""
    m = run.manifest
    commit = m.get("git_commit")
    date = str(m.get("created") or "date not recorded")[:10]
    what = f"`{command_text(m.get('command', '?'))}`" + (f" ({params})" if params else "")
    return (f"Run {what}: commit {f'`{commit[:10]}`' if commit else 'not recorded'}, "
            f"{_versions_text(m.get('versions'))}; {date}; {_machine_text(m.get('machine'))}. "
            f"Stored in `{RESULTS.as_posix()}/{run.name}/`.")


def robot_name(robot) -> str:
    """A manifest's robot: its name (a configuration records the robot by content)."""
    return str(robot.get("name", "?")) if isinstance(robot, dict) else str(robot)


def eval_params(run: Run) -> str:
    """An evaluate run's settings, from its manifest."""
    c = run.manifest.get("config") or {}
    sim = c.get("sim") or {}
    mapping = sim.get("mapping") if isinstance(sim.get("mapping"), dict) else {}
    shape = f"{mapping['shape']} hip" if "shape" in mapping else "sine hip"
    parts = [robot_name(sim.get("robot", "?")), f"{sim.get('seconds', 0):g} s", count(c.get("seeds", "?"), "seed"),
             f"{sim.get('frequency_hz', 0):g} Hz", count(len(c.get("modes", [])), "mode"), shape]
    w = c.get("weights")
    if isinstance(w, dict):
        parts.append("weights " + ", ".join(f"{k} {v:g}" for k, v in w.items()))
    return ", ".join(parts)


# ----------------------------------------------------------------------------- formatting
def count(n, word: str) -> str:
    """``1 seed``, ``3 seeds``."""
    return f"{n} {word}" + ("" if n == 1 else "s")


def fmt(v, spec: str = ".3f") -> str:
    """A number for a table: ``inf``, ``-`` for missing or NaN."""
    if v is None or isinstance(v, str):
        return "-" if v in (None, "") else str(v)
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return format(v, spec)


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def lags(v, spec=".2f") -> str:
    return " ".join(fmt(x, spec) for x in v) if v else "-"


def phases(v) -> str:
    """Lags in cycles, on the circle: 0.997 is shown as 0.00, not 1.00."""
    out = []
    for x in v or []:
        if not isinstance(x, (int, float)) or math.isnan(x):
            out.append("-")
            continue
        y = round(x % 1.0, 2)
        out.append(f"{0.0 if y >= 1.0 else y:.2f}")
    return " ".join(out) or "-"


def _selection_cell(name: str, scores: dict) -> str:
    tie = scores.get("tie") or []
    if name == scores.get("selected"):
        return "**selected**" if scores.get("decided") else "**selected** (tie)"
    return "tie" if name in tie else ""


def _tie_sentence(scores: dict) -> str:
    sel = scores.get("selected")
    if sel is None:
        return "Nothing selected: no mode stayed upright in every seed."
    if scores.get("decided"):
        return f"Selected: **{sel}**, ahead of every other mode beyond the 95% interval of the paired difference."
    diffs = {d["b"]: d for d in (scores.get("decision") or {}).get("differences", [])}
    others = [m for m in scores.get("tie") or [] if m != sel]
    parts = []
    for m in others:
        d = diffs.get(m)
        if d:
            need = d.get("seeds_needed")
            parts.append(f"{m} ({d['mean']:+.3f} ± {d['half_width']:.3f}"
                         + (f"; about {need:.0f} seeds would separate them" if isinstance(need, float)
                            and math.isfinite(need) else "") + ")")
        else:
            parts.append(m)
    return (f"Selected: **{sel}**, but it is a **tie**: the 95% interval of its paired difference of totals to "
            f"{', '.join(parts)} includes 0 (`\"decided\": false` in `scores.json`).")


# ----------------------------------------------------------------------------- evaluate tables
def headline(run: Run) -> str:
    s = run.json("scores.json")
    rows = []
    for i, r in enumerate(s["modes"], 1):
        ci = (r.get("ci95") or {}).get("score")
        rows.append([str(i), r["name"], fmt(r["score"]) + (f" ± {ci:.3f}" if isinstance(ci, float) else ""),
                     fmt(r["forward_speed_mps"]), fmt(r["cost_of_transport"], ".2f"),
                     f"{r.get('n_upright', '?')}/{len(s.get('seeds', []))}", _selection_cell(r["name"], s)])
    return (table(["rank", "mode", "score ± 95%", "speed m/s", "CoT", "upright seeds", "selection"], rows)
            + "\n\n" + _tie_sentence(s) + "\n\n" + provenance(run, eval_params(run)))


def evaluate_scores(run: Run) -> str:
    s = run.json("scores.json")
    rows = []
    for i, r in enumerate(s["modes"], 1):
        rows.append([str(i), r["name"], f"{fmt(r['score'])} ± {fmt(r.get('score_std'))}",
                     *(fmt(r[k], ".2f") for k in ("stability", "energy", "speed", "gait")),
                     fmt(r["forward_speed_mps"]), fmt(r["cost_of_transport"], ".2f"), fmt(r["work_j"], ".0f"),
                     f"{fmt(r['roll_rms_deg'], '.1f')}/{fmt(r['pitch_rms_deg'], '.1f')}",
                     fmt(r["phase_error_cycles"]), "yes" if r["upright"] else "no", _selection_cell(r["name"], s)])
    head = ["rank", "mode", "score ± spread", "stability", "energy", "speed", "gait", "speed m/s", "CoT",
            "work J", "roll/pitch RMS deg", "phase err", "upright", "selection"]
    pareto = ", ".join(s.get("pareto") or []) or "(none)"
    return (table(head, rows) + f"\n\n{_tie_sentence(s)} Pareto front (speed, CoT, stability): {pareto}.\n\n"
            + provenance(run, eval_params(run)))


def evaluate_decision(run: Run) -> str:
    s = run.json("scores.json")
    d = s.get("decision") or {}
    rows = [[x["a"], x["b"], f"{x['mean']:+.3f} ± {x['half_width']:.3f}", "yes" if x["separated"] else "**no: tie**",
             fmt(x.get("seeds_needed"), ".0f")] for x in d.get("differences", [])]
    return (table(["best", "other", "difference of totals ± 95%", "separated", "seeds that would separate"], rows)
            + "\n\n" + provenance(run, eval_params(run)))


def _pm(row: dict, key: str, spec: str) -> str:
    """A row's mean with its 95% half-width when it has one."""
    ci = row.get("ci95") or {}
    return fmt(row[key], spec) + (f" ± {fmt(ci[key], spec)}" if key in ci else "")


def evaluate_energy(run: Run) -> str:
    s = run.json("scores.json")
    rows = []
    for r in s["modes"]:
        rows.append([r["name"], _pm(r, "score", ".3f"), _pm(r, "forward_speed_mps", ".3f"),
                     _pm(r, "cost_of_transport", ".2f"), _pm(r, "cot_positive", ".2f"), _pm(r, "cot_electrical", ".1f"),
                     " / ".join(fmt(r[k], ".0f") for k in ("work_j", "positive_work_j", "electrical_energy_j"))])
    return (table(["mode", "score ± 95%", "speed m/s ± 95%", "CoT abs", "CoT positive", "CoT electrical",
                   "work J abs / pos / el"], rows) + "\n\n" + provenance(run, eval_params(run)))


def _intended_lags(row) -> list:
    from cpg_mj.network.modes import parse_mode

    return list(parse_mode(str(row["c"]).replace(" ", "")).intended_lags)


def evaluate_footfalls(run: Run) -> str:
    s = run.json("scores.json")
    rows = []
    for r in s["modes"]:
        ci = (r.get("ci95") or {}).get("footfall_error_cycles")
        rows.append([r["name"], phases(_intended_lags(r)[1:]), phases((r.get("touchdown_lags") or [])[1:]),
                     fmt(r["footfall_error_cycles"]) + (f" ± {fmt(ci)}" if ci is not None else ""),
                     fmt(r["phase_error_cycles"]), lags(r.get("touchdowns_per_cycle"), ".1f"),
                     lags(r.get("duty_factor")), fmt(r.get("limb_phase"), ".2f"), str(r.get("gait_class", "-"))])
    head = ["mode", "intended lags RF LH RH", "touchdown lags RF LH RH", "footfall error ± 95%", "hip phase error",
            "touchdowns per cycle", "duty LF RF LH RH", "limb phase", "class"]
    return table(head, rows) + "\n\n" + provenance(run, eval_params(run))


def evaluate_gait(run: Run) -> str:
    s = run.json("scores.json")
    rows = [[r["name"], fmt(r["phase_error_cycles"]), fmt(r.get("gait_period_s")), lags(r.get("duty_factor")),
             fmt(r["forward_speed_mps"]), fmt(r.get("lateral_drift_m"), "+.2f"), fmt(r.get("min_torso_up")),
             fmt(r.get("hip_saturation"), ".0%")] for r in s["modes"]]
    head = ["mode", "hip phase error (cycles)", "gait period s", "duty factor LF RF LH RH", "speed m/s",
            "lateral drift m", "min torso_up", "hip saturation"]
    return table(head, rows) + "\n\n" + provenance(run, eval_params(run))


# ----------------------------------------------------------------------------- scenarios
def _robustness_columns():
    from cpg_mj.studies.scenarios import ROBUSTNESS_COLUMNS

    return ROBUSTNESS_COLUMNS


def _threshold(scenario: str, t: dict) -> str:
    from cpg_mj.studies.scenarios import threshold_text

    return threshold_text(scenario, t)


def robustness(run: Run) -> str:
    suite = run.json("robustness.json")
    sc = suite["scenarios"]
    modes = list(next(iter(sc.values()))["scores"])
    cols = []
    for s, k, label in _robustness_columns():
        if s in sc and all(k in sc[s]["thresholds"][m] for m in modes):
            cols.append((s, k, label))
    rows = [[m] + [_threshold(s, sc[s]["thresholds"][m][k]) for s, k, _ in cols] for m in modes]
    sel = []
    for name, d in list(sc.items()) + [("overall", suite["overall"])]:
        x = d["selection"]
        sel.append([name, str(x["selected"]), "no" if x["decided"] else "**tie**: " + ", ".join(x["tie"])])
    return (table(["mode"] + [c[2] for c in cols], rows)
            + "\n\nThreshold, then [hardest level that held, easiest that failed); pushes: dv50 (half the gait "
            "phases fail) [95% interval].\n\n"
            + table(["criterion", "selected", "tie?"], sel) + "\n\n" + provenance(run, eval_params(run)))


def speed_range(run: Run) -> str:
    d = run.json("speed_range.json")
    rows = []
    for name in d["curves"]:
        mc, fz = d["min_cot"].get(name), d["fastest"].get(name)
        if not mc:
            rows.append([name, "-", "-", "-"])
            continue
        rows.append([name, fmt(mc["cot"], ".2f"), f"{fmt(mc['speed_mps'])} ({fmt(mc['froude'])})",
                     f"{fmt(fz['speed_mps'])} ({fmt(fz['froude'])})"])
    wt = (d.get("walk_trot") or {}).get("crossings") or []
    cross = "; ".join(f"{c['speed_mps']:.3f} m/s, Froude {c['froude']:.3f} ({c['cheaper_below']} cheaper below, "
                      f"{c['cheaper_above']} above)" for c in wt) or "none in the range"
    return (table(["mode", "min CoT", "at m/s (Froude)", "fastest m/s (Froude)"], rows)
            + f"\n\nWalk-trot crossing: {cross}; {len(d.get('crossings', []))} crossings of all curves in "
            f"`speed_range.json`.\n\n" + provenance(run, eval_params(run)))


# ----------------------------------------------------------------------------- robots
def robot_modes(runs: list[Run]) -> str:
    names = None
    rows, lines = [], []
    for run in runs:
        s = run.json("scores.json")
        by = {r["name"]: r for r in s["modes"]}
        if names is None:
            names = [m["name"] for m in run.manifest["config"]["modes"]]
        cells = []
        for m in names:
            r = by.get(m)
            cell = "-" if r is None else f"{fmt(r['forward_speed_mps'], '+.3f')} / {fmt(r['cost_of_transport'], '.1f')}"
            cells.append(f"**{cell}**" if m == s.get("selected") else cell)
        sel = str(s.get("selected"))
        if s.get("selected") is not None and not s.get("decided"):
            sel += " (tie: " + ", ".join(s.get("tie") or []) + ")"
        up = sum(1 for r in s["modes"] if r["upright"])
        rows.append([robot_name(run.manifest["config"]["sim"]["robot"])] + cells + [f"{up}/{len(s['modes'])}", sel])
        lines.append(provenance(run, eval_params(run)))
    return (table(["robot"] + (names or []) + ["modes upright", "selected"], rows)
            + "\n\nEach cell: forward speed m/s / cost of transport (means over the seeds; a CoT of `inf`: the mode "
            "did not advance in at least one seed); **bold**: the selected mode.\n\n" + "\n".join(f"- {x}" for x in lines))


def robots_derived(run: Run) -> str:
    def span(v, spec):
        if not v:
            return "-"
        lo, hi = v
        return fmt(lo, spec) if abs(hi - lo) < 0.05 * max(abs(hi), 1e-9) else f"{fmt(lo, spec)}-{fmt(hi, spec)}"

    rows = [[r["name"], fmt(r["mass_kg"], ".1f"), fmt(r["standing_height_m"]),
             f"{span(r['hip_hz'], '.1f')} / {span(r['hip_zeta'], '.2f')}",
             f"{span(r['knee_hz'], '.1f')} / {span(r['knee_zeta'], '.2f')}", ", ".join(r["servos"]), r["origin"]]
            for r in run.json("robots.json")]
    return (table(["robot", "mass kg", "standing height m", "hip servo Hz / zeta", "knee servo Hz / zeta", "servos",
                   "model from"], rows) + "\n\n" + provenance(run, "every registered robot"))


# ----------------------------------------------------------------------------- the network
def paper_params(run: Run) -> str:
    p = run.json("summary.json")["params"]
    return (f"A {p['A']:g}, B {p['B']:g}, eps {p['eps']:g}, k {p['k']:g}, dt {p['dt']:g}, "
            f"dead zone {p['dead_zone']} {p['dead_zone_width']:g}")


def paper_table3(run: Run) -> str:
    rows = [[m["name"], "`" + str(m["c"]).replace(" ", "") + "`", ", ".join(m["targets"]), lags(m["lags"])]
            for m in run.json("table3_modes.json")]
    return (table(["mode", "c (c11 c12 ... c42)", "targets X_1..X_4", "intended lags LF RF LH RH (cycles)"], rows)
            + "\n\n" + provenance(run, paper_params(run)))


def paper_steady_state(run: Run) -> str:
    s = run.json("summary.json")

    def rng(v):
        return f"{min(v):.4f}-{max(v):.4f}"

    rows = [[r["mode"], fmt(r["max_error_cycles"]), rng(r["amplitude_ratio"]), rng(r["period_ratio"]),
             "yes" if r["locked"] else "**no**"] for r in s["steady_state"]]
    return (table(["mode", "max phase error (cycles)", "amplitude / 2A", "period / (2 pi / B)", "locked"], rows)
            + f"\n\ntau measured on the rhythm generator's limit cycle: {s['tau']:.4f}.\n\n"
            + provenance(run, paper_params(run)))


def paper_relock(run: Run) -> str:
    s = run.json("summary.json")
    rows = [[r["mode"] + (" (start)" if r["from_step"] == 0 else ""), f"{r['from_step']}-{r['to_step']}",
             fmt(r["window_cycles"], ".1f"),
             "never" if r["relock_cycles"] is None or not math.isfinite(r["relock_cycles"])
             else f"{r['relock_cycles']:.2f} cycles", fmt(r["final_error_cycles"])] for r in s["fig6_relock"]]
    return (table(["window", "steps", "cycles in window", "relocked after", "final error (cycles)"], rows)
            + "\n\n" + provenance(run, paper_params(run)))


def dead_zone_readings(run: Run) -> str:
    d = run.json("dead_zone.json")
    n = d["random_starts"]
    rows = [[f"`{k}`", f"{r['modes_locked']}/8", fmt(r["max_error_cycles"]), f"{100 * r['max_amplitude_dev']:.1f}%",
             f"{100 * r['random_locked_fraction']:.0f}%", fmt(r["random_worst_error_cycles"]),
             fmt(r["dead_band_cycles"])] for k, r in d["readings"].items()]
    head = ["reading", "modes locked (paper start)", "max error (cycles)", "max amplitude deviation",
            f"locked from {n} random starts per mode", "worst error, random starts", "uncorrected band (cycles)"]
    return table(head, rows) + "\n\n" + provenance(
        run, f"paper's parameters, {d['steps']} steps, errors over the last {d['window']}, {n} random starts")


def dead_zone_grid(run: Run) -> str:
    g = run.json("dead_zone.json")["grid"]
    cell = {(p["A"], p["k"]): p for p in g["points"]}
    rows = [[f"{A:g}"] + [(lambda p: (f"**{p['modes_locked']}/8 ({p['max_error_cycles']:.3f})**" if (A, k) == (0.5, 1.0)
                                      else f"{p['modes_locked']}/8 ({p['max_error_cycles']:.3f})"))(cell[A, k])
                          for k in g["k"]] for A in g["A"]]
    return (table(["A \\ k"] + [f"{k:g}" for k in g["k"]], rows)
            + "\n\nModes locked, worst error in cycles; paper start, `upper` dead zone of width 0.3; **bold**: the "
            "paper's values.\n\n" + provenance(run, f"{g['steps']} steps, errors over the last {g['window']}"))


# ----------------------------------------------------------------------------- sweeps, transitions, drive, bench
def sweep_table(run: Run) -> str:
    s = run.json("summary.json")
    hm = s.get("heatmap") or {}
    x, y = hm.get("x"), hm.get("y")
    cells = hm.get("cells") or []
    if not (x and y):
        rows = [[w["mode"], fmt(w["score"]), ", ".join(f"{k} = {w[k]:g}" for k in s["swept"])] for w in s["winners"]]
        body = table(["winner", "score", "point"], rows)
    else:
        xs = sorted({c[x] for c in cells})
        ys = sorted({c[y] for c in cells})
        at = {(c[x], c[y]): c for c in cells}
        rows = [[f"{x} = {a:g}"] + [(f"{at[a, b]['mode']} {fmt(at[a, b]['score'])} (+{fmt(at[a, b]['margin'])})"
                                     if (a, b) in at else "-") for b in ys] for a in xs]
        body = table([f"{x} \\ {y}"] + [f"{b:g}" for b in ys], rows)
        if hm.get("aggregated_over"):
            body += "\n\nEach cell is the majority over " + ", ".join(hm["aggregated_over"]) + "."
    sw = run.json("sweep.json")
    fixed = ", ".join(f"{k} = {v}" for k, v in (sw.get("fixed") or {}).items())
    return (body + "\n\nWinner, its score and its lead over the runner-up.\n\n"
            + provenance(run, f"{s['points']} points; fixed: {fixed or 'defaults'}"))


def transitions_table(run: Run) -> str:
    t = run.json("transitions.json")
    modes = [m["name"] for m in t["modes"]]
    safe = {st: {a: [] for a in modes} for st in ("instant", "blend")}
    falls = {"instant": 0, "blend": 0}
    for p in t["pairs"]:
        if p.get("control"):
            continue
        falls[p["style"]] += p["n_fell"]
        if p["safe"]:
            safe[p["style"]][p["from"]].append(p["to"])
    n_pairs = len(modes) * (len(modes) - 1)
    rows = [[a, ", ".join(safe["instant"][a]) or "(none)", ", ".join(safe["blend"][a]) or "(none)"] for a in modes]
    s = t["settings"]
    counts = "; ".join(f"{st}: {sum(len(v) for v in safe[st].values())} of {n_pairs} pairs safe, "
                       f"{falls[st]} runs fell" for st in ("instant", "blend"))
    ff = {st: {p["to"]: p.get("false_fail_rate") for p in t["pairs"] if p.get("control") and p["style"] == st}
          for st in ("instant", "blend")}
    ctrl = ""
    if any(ff.values()):
        worst = max((v for d in ff.values() for v in d.values() if v is not None), default=float("nan"))
        ctrl = ("\n\nControl runs (each mode switched to itself), judged against the other control runs' steady "
                "band: the share that fails its own relock test, per mode (instant / blend): "
                + ", ".join(f"{m} {fmt(ff['instant'].get(m), '.2f')} / {fmt(ff['blend'].get(m), '.2f')}" for m in modes)
                + f"; at most {fmt(worst, '.2f')}.")
    return (table(["from", "safe to (instant)", f"safe to (blend over {s['blend_cycles']:g} cycles)"], rows)
            + f"\n\n{counts}. {t.get('safe_definition', '')}{ctrl}\n\n"
            + provenance(run, f"{t['robot']}, {count(s['seeds'], 'seed')} x {count(s['phases'], 'switch phase')}, "
                              f"{s['before_s']:g} s before and {s['after_s']:g} s after the switch"))


def drive_table(run: Run) -> str:
    from cpg_mj.studies.drive_report import oracle_text, separate_text

    d = run.json("drive.json")
    rows = []
    for c in d["controllers"]:
        diff = c.get("minus_selector_j_per_m")
        rows.append([c["controller"] + (f" ({', '.join(c['modes_used'])})" if c["controller"] == "selector" else ""),
                     f"{c['falls']}/{c['seeds']}", f"{c['completed']}/{c['seeds']}", fmt(c["switches"], "g"),
                     fmt(c["energy_per_m_j"], ".1f"), "-" if diff is None else ci(diff),
                     c.get("verdict", "-"), fmt(c["tracking_rms_mps"]), fmt(c["unreached_s"], ".1f")])
    sw = ", ".join(f"{x['from']} -> {x['to']} at {x['t']:.1f} s" for x in d.get("selector_switches", [])) or "none"
    s = d["summary"]
    if "best_fixed_seeds_to_separate" not in s:  # stored before drives said it: from the stored runs
        from cpg_mj.studies.drive import aggregate_metrics, summary

        s = {**s, "best_fixed_seeds_to_separate": summary(aggregate_metrics(d["runs"]))["best_fixed_seeds_to_separate"]}
    st = d.get("settings", {})
    verdict = (f"The selector fell in {s['selector_falls']} of {s['seeds']} seeds and completed "
               f"{s['selector_completed']}; it beats every fixed mode that completes: "
               f"**{'yes' if s['beats_every_completing_fixed_mode'] else 'no'}**; against the best fixed mode "
               f"({s['best_fixed']}): **{s['versus_best_fixed']}**{separate_text(s)}.")
    if "oracle" in s:  # runs that measured each segment
        verdict += " " + oracle_text(s["oracle"])
    return (table(["controller", "falls", "completed", "switches", "energy per metre J/m",
                   "minus selector J/m (paired 95%)", "verdict", "tracking RMS m/s", "unreached s"], rows)
            + f"\n\n{verdict} Selector switches (seed 0): {sw}.\n\n"
            + provenance(run, f"course `{d['course']['name']}`, {count(st.get('seeds', '?'), 'seed')}"))


def drive_seeds_table(run: Run) -> str:
    """A drive's table, then per seed the selector and the best fixed mode: energy per
    metre over the course and on each segment, and their difference."""
    d = run.json("drive.json")
    best = d["summary"]["best_fixed"]
    runs = {(r["controller"], r["seed"]): r for r in d["runs"]}
    seeds = sorted({r["seed"] for r in d["runs"]})
    nseg = len(d["runs"][0]["segments"])

    def segs(r):
        return [fmt(g["work_j"] / g["path_m"], ".1f") if g["path_m"] > 0 else "-" for g in r["segments"]]

    rows = []
    for sd in seeds:
        a, b = runs.get(("selector", sd)), runs.get((best, sd))
        if a is None or b is None:
            continue
        rows.append([str(sd), fmt(a["energy_per_m_j"], ".1f"), fmt(b["energy_per_m_j"], ".1f"),
                     fmt(b["energy_per_m_j"] - a["energy_per_m_j"], "+.1f"), " / ".join(segs(a)), " / ".join(segs(b))])
    head = ["seed", "selector J/m", f"{best} J/m", "difference J/m",
            f"selector per segment J/m ({nseg} segments)", f"{best} per segment J/m"]
    return drive_table(run) + "\n\nPer seed:\n\n" + table(head, rows)


def merged_study_table(runs: list[Run]) -> str:
    """What the selector knows of the ground and the switches, from one drive study or
    several merged (as ``drive_data.py --study A B ...`` merges them)."""
    from cpg_mj.studies.drive_data import merge_studies, study_grounds, terrain_from_study, terrain_limit, terrain_ratio

    if not runs:
        return "No stored runs yet: see the commands above."
    docs = [r.json("drive_study.json") for r in runs]
    d = merge_studies(docs)
    d["wall_s"] = sum(x["wall_s"] for x in docs)
    grounds = study_grounds(d)
    speeds = [g["speed_mps"] for g in grounds]
    terrain, sw = terrain_from_study(d), d["switches"]
    names = {"slope_up": "up to (deg)", "slope_down": "down to (deg)", "friction": "mu down to",
             "rough": "rough to (cm)"}
    rows = []
    for m, t in terrain.items():
        cells = [m]
        for k in names:
            q = terrain_limit(t, k)
            if q in (0.0, math.inf):
                cells.append("none")
                continue
            ratios = " / ".join(f"{terrain_ratio(t, k, q, v):.2f}" for v in speeds)
            cells.append(f"{q * 100 if k == 'rough' else q:g} (x {ratios})")
        rows.append(cells)
    return (table(["mode"] + list(names.values()), rows)
            + f"\n\nEach cell: the hardest level crossed by every seed, with every easier level, at every speed "
              f"({', '.join(f'{v:g}' for v in speeds)} m/s), and the energy per metre there over flat ground at each "
              f"speed (x ratios), seeds {', '.join(str(s) for s in grounds[0]['seeds'])}. Switches: "
              f"{_switches_text(sw)}. "
              f"The {'study' if len(runs) == 1 else f'{len(runs)} studies merged'} took {d['wall_s']:.0f} s.\n\n"
            + "\n\n".join(provenance(r, f"{d['robot']}, modes {', '.join(d['modes'])}") for r in runs))


def _switches_text(sw: dict) -> str:
    """A drive study's switch study in a phrase: the safe pairs, the unsafe ones, the excess energy."""
    pairs = sw["pairs"]
    unsafe = [f"{p['from']} -> {p['to']}" for p in pairs if not p["safe"]]
    ex = [p["excess_j"] for p in pairs if p["safe"]] or [math.nan]
    sp = ", ".join(f"{s['speed_mps']:g}" for s in sw["speeds"])
    return (f"{sum(p['safe'] for p in pairs)} of {len(pairs)} safe at every speed of {sp} m/s both modes reach "
            f"(unsafe: {', '.join(unsafe) or 'none'}); excess energy {min(ex):.0f} to {max(ex):.0f} J")


def switch_study_line(r: Run) -> str:
    """A switch-only drive study (``--only switches``): how many switches were safe, their
    excess energy, the blend they were made with, and what it took."""
    d = r.json("drive_study.json")
    sw = d["switches"]
    return (f"Switches blended over {sw.get('blend_cycles', 0.0):g} gait cycle(s): {_switches_text(sw)}; seeds {', '.join(str(x) for x in sw['seeds'])}; "
            f"the study took {d['wall_s']:.0f} s.\n\n" + provenance(r, f"{d['robot']}, modes {', '.join(d['modes'])}"))


def ramp_table(runs: list[Run]) -> str:
    """A ground-only drive study of slopes up at several speeds (``--levels``,
    ``--ground-speeds``): each mode's energy ratio per level and speed, or where it fell;
    beside it what the shipped study (two speeds) predicts at the speeds between."""
    from cpg_mj.studies.drive_data import terrain_from_study, terrain_ratio

    by = {r.name: r for r in runs}
    if "drive-ramp" not in by:
        return "No stored runs yet: see the commands above."
    d = by["drive-ramp"].json("drive_study.json")
    grounds = d["ground"]
    speeds = [g["speed_mps"] for g in grounds]
    levels = grounds[0]["levels"]["slope_up"]
    shipped = terrain_from_study(by["drive-study"].json("drive_study.json")) if "drive-study" in by else {}
    between = [v for v in speeds if v not in {r[3] for t in shipped.values() for r in t.get("slope_up", [])}]
    head = ["mode"] + [f"{q:g} deg" for q in levels] + [f"shipped study's {q:g} deg at {v:g} m/s (interpolated)"
                                                      for q in levels[:1] for v in between]
    rows = []
    for m in d["modes"]:
        cells = [m]
        for j, q in enumerate(levels):
            got = [g["modes"][m]["slope_up"][j] for g in grounds]
            cells.append(" / ".join(f"{r[2]:.2f}" if r[1] else "fell" for r in got))
        for v in between:
            t = shipped.get(m, {})
            r = terrain_ratio(t, "slope_up", levels[0], v) if t else math.nan
            cells.append("-" if not math.isfinite(r) else f"{r:.2f}")
        rows.append(cells)
    same = _same_rows(d, by["drive-study"].json("drive_study.json")) if "drive-study" in by else None
    again = "" if same is None else (
        f" Its {same[0]} cells at the levels and speeds the shipped study measured too are "
        + ("those of the shipped study, bit for bit." if same[1] else "NOT those of the shipped study."))
    return (table(head, rows)
            + f"\n\nEach cell: the energy per metre up the ramp over flat ground at "
              f"{' / '.join(f'{v:g}' for v in speeds)} m/s, or `fell` where a seed of "
              f"{', '.join(str(s) for s in grounds[0]['seeds'])} fell or did not finish. The study took "
              f"{d['ground_s']:.0f} s.{again}\n\n" + provenance(by["drive-ramp"], f"{d['robot']}, modes {', '.join(d['modes'])}"))


def _same_rows(a: dict, b: dict) -> tuple[int, bool] | None:
    """How many (mode, slope, speed) results two drive studies share, and whether they are
    all equal (pass and ratio, exactly); None if they share none."""
    def rows(d):
        return {(m, r[0], g["speed_mps"]): (r[1], r[2]) for g in d["ground"] for m, t in g["modes"].items()
                for r in t.get("slope_up", [])}
    ra, rb = rows(a), rows(b)
    common = sorted(set(ra) & set(rb))
    return (len(common), all(str(ra[k]) == str(rb[k]) for k in common)) if common else None


def _median(size: dict, key: str, spec: str) -> str:
    """A bench median with its min-max over the rounds."""
    q = size.get("spread", {}).get(key, {})
    return f"{fmt(size.get(key), spec)} ({fmt(q.get('min'), spec)}-{fmt(q.get('max'), spec)})" if q \
        else fmt(size.get(key), spec)


def _motion_over_limit(size: dict) -> str:
    """The median (min-max) over the rounds of the replay's speed over the limit's: what the
    pipeline's own motion costs MuJoCo against the standing robot, the most pipeline / limit
    can reach."""
    rounds = size.get("per_round", {})
    q, lim = rounds.get("replay_steps_per_s"), rounds.get("limit_steps_per_s")
    if not q or not lim:
        return "-"
    sp = spread([a / b for a, b in zip(q, lim)])  # as the bench reports its own ratios
    return f"{fmt(sp['median'], '.2f')} ({fmt(sp['min'], '.2f')}-{fmt(sp['max'], '.2f')})"


def bench_table(run: Run) -> str:
    b = run.json("bench.json")

    def row(label, s):
        ratio = _median(s, "ratio", ".2f") if s.get("ratio") is not None \
            else f"fault: {s.get('fault', 'no valid ratio')}"
        replay = _median(s, "replay_steps_per_s", ",.0f") if "replay_steps_per_s" in s else "-"
        to_replay = _median(s, "ratio_to_replay", ".2f") if "ratio_to_replay" in s else "-"
        return [label, _median(s, "limit_steps_per_s", ",.0f"), _median(s, "pipeline_steps_per_s", ",.0f"), ratio,
                replay, _motion_over_limit(s), to_replay]

    rows = [row(n, s) for n, s in b["sizes"].items()]
    closed = b.get("closed_loop_sizes") or ({str(b["closed_loop"].get("sims", 32)): b["closed_loop"]}
                                            if b.get("closed_loop") else {})
    rows += [row(f"{n}, closed loop", c) for n, c in closed.items()]
    step = "".join(
        f" The closed loop's motion at {n} simulations replayed in one MuJoCo call per control step, as the loop "
        f"calls it: {_median(c, 'step_replay_steps_per_s', ',.0f')} steps/s, that call pattern alone / limit "
        f"{_median(c, 'step_replay_over_limit', '.2f')}, the closed-loop pipeline / it "
        f"{_median(c, 'ratio_to_step_replay', '.2f')}." for n, c in closed.items() if "step_replay_steps_per_s" in c)
    work = "".join(
        f" Per physics step at {n} simulations, MuJoCo's solver took {fmt(w['motion']['solver_iterations'], '.2f')} "
        f"iterations with {fmt(w['motion']['contacts'], '.2f')} contacts on the pipeline's motion, and "
        f"{fmt(w['standing']['solver_iterations'], '.2f')} with {fmt(w['standing']['contacts'], '.2f')} on the "
        "standing robot the limit steps." for n, s in b["sizes"].items() if (w := s.get("physics_per_step")))
    v = b.get("video_per_frame") or {}
    load = b.get("load_before"), b.get("load_after")
    extra = (f"pipeline / limit (best at >= 32 simulations): {fmt(b.get('pipeline_over_limit'), '.2f')}; "
             f"closed loop / limit" + (" (best at >= 32 simulations)" if len(closed) > 1 else "")
             + f": {fmt(b.get('closed_loop_over_limit'), '.2f')}; "
             f"video {fmt(v.get('wall_s_per_s'), '.2f')} s of wall time per second of 640x480 video "
             f"(render {fmt(v.get('render_ms_per_frame'), '.1f')} ms, encode {fmt(v.get('encode_ms_per_frame'), '.1f')} "
             f"ms per frame); load average before {lags(load[0], '.1f')}, after {lags(load[1], '.1f')}.")
    return (table(["simulations", "physics limit steps/s", "pipeline steps/s", "pipeline / limit",
                   "its motion replayed, steps/s", "replay / limit", "pipeline / replay"], rows)
            + f"\n\nMedians over {b.get('rounds', '?')} rounds (min-max)"
            + (f", the limit, the pipeline and the replay advancing in turn by slices of {b['slice_steps']} control "
               "steps" if b.get("slice_steps") else ", alternating whole runs") + f". {extra}{step}{work}\n\n"
            + provenance(run, f"{b.get('robot')}, {b.get('control_steps')} control steps per run"))


def study_times_table(runs: list[Run]) -> str:
    """Each study's wall time as a user waits for it (``bench --commands ...``), beside the
    15-minute target scaled to the physics limit of the run that measured it. A study
    measured in a later run (after its defaults changed) takes its row from there."""
    if not runs:
        return "No stored runs yet: see the commands above."
    got: dict = {}
    for run in runs:
        b = run.json("bench.json")
        for name, r in b["commands"].items():
            got[name] = (run, b, r)
    rows, used = [], []
    for name, (run, b, r) in got.items():
        used += [run] if run not in used else []
        target = _study_target(b)
        if "error" in r:
            rows.append([name, "-", "-", "-", f"failed: {r['error']}"])
            continue
        mins = r["wall_s"] / 60
        verdict = "-" if target is None else ("yes" if mins <= target else "NO") + f" ({target:.1f} min)"
        rows.append([name, fmt(mins, ".1f"), f"{100 * r['cores_busy']:.0f}%", verdict,
                     "`cpg-mj " + " ".join(r.get("shown_argv") or r["argv"]) + "`"])
    text = []
    for run in used:
        b = run.json("bench.json")
        limit, target = b.get("limit_steps_per_s"), _study_target(b)
        names = ", ".join(n for n, (rr, _, _) in got.items() if rr is run)
        text.append(f"`{run.name}` ({names}): each in a fresh process, one after the other, with nothing else running "
                    f"(load average before {lags(b.get('load_before'), '.1f')}, after "
                    f"{lags(b.get('load_after'), '.1f')}); the machine's physics limit (32 simulations) was "
                    f"{fmt(limit, ',.0f')} steps/s, {fmt(limit / 130e3 if limit else None, '.2f')} of the 130,000 "
                    f"steps/s the time targets assume, so the 15-minute target is {fmt(target, '.1f')} minutes there.")
    return (table(["study (defaults)", "wall time, min", "cores busy", "within the target", "command"], rows)
            + "\n\n" + "\n\n".join(text) + "\n\n"
            + "\n\n".join(provenance(r, f"{r.json('bench.json').get('robot')}") for r in used))


def _study_target(b: dict) -> float | None:
    """The 15-minute target scaled to a bench run's physics limit (None without one)."""
    limit = b.get("limit_steps_per_s")
    return 15.0 / (limit / 130e3) if limit else None


def scale_table(run: Run) -> str:
    """``bench --scale``: the suite and transitions on 1 and 2 single-thread workers."""
    sc = run.json("bench.json")["scale"]
    rows = []
    for name in ("suite", "transitions"):
        d = sc[name]
        w1, w2 = d["workers_1"], d["workers_2"]
        rows.append([name, str(d["tasks"]), fmt(w1["wall_s"], ".0f"), fmt(w2["wall_s"], ".0f"),
                     f"{d['speedup']:.2f}x", f"{100 * d['busy']:.0f}%", "yes" if d["same_results"] else "NO"])
    return (table(["study", "tasks", "1 worker, s", "2 workers, s", "speed-up", "busy (2 workers)", "same results"],
                  rows)
            + "\n\n" + provenance(run, f"{sc.get('robot')}, modes {', '.join(sc.get('modes', []))}"))


# ----------------------------------------------------------------------------- package blocks
def convergence_table(run: Run) -> str:
    d = run.json("convergence.json")
    rows = [[r["variant"], fmt(r["timestep_s"] * 1e3, ".2f"), str(r["iterations"]), str(r["condim"]),
             fmt(r["cot"], ".3f"), f"{r['cot_change_pct']:+.1f}%", fmt(r["speed_mps"], ".3f"),
             f"{r['speed_change_pct']:+.1f}%", fmt(r["slip_ratio"], ".3f"), r["upright"]] for r in d["rows"]]
    text = table(["variant", "timestep (ms)", "solver iterations", "condim", "CoT", "CoT change", "speed m/s",
                  "speed change", "slip ratio", "upright"], rows)
    verdict = "converged" if d["timestep_converged"] else "NOT converged"
    text += (f"\n\nTimestep {verdict}: halving it changes CoT by {d['rows'][1]['cot_change_pct']:+.1f}% "
             "(the bound is 5%).")
    return text + "\n\n" + provenance(run, f"{d['robot']}, {d['mode']}, {d['seconds']:g} s x {d['seeds']} seeds")


def mapping_shapes_table(run: Run) -> str:
    d = run.json("mapping_shapes.json")
    rows = [[r["mode"], r["shape"], r["upright"], fmt(r["speed_mps"]), fmt(r["cot"], ".2f"), fmt(r["slip_ratio"], ".2f"),
             fmt(r["touchdowns_per_cycle_max"], ".2f"), fmt(r["footfall_error_cycles"], ".3f"),
             " ".join(f"{x:.2f}" for x in r["duty_factor"])] for r in sorted(d["rows"], key=lambda r: r["mode"])]
    text = table(["mode", "hip shape", "upright", "speed m/s", "CoT", "slip ratio", "most touchdowns per cycle",
                  "footfall error (cycles)", "duty factor LF RF LH RH"], rows)
    if d.get("robot_rows"):
        rr = [[r["robot"], r["shape"], f"{r['upright']}/{r['modes']}", f"{r['forward']}/{r['modes']}",
               fmt(r["median_speed_mps"]), fmt(r["median_cot"], ".2f"), fmt(r["median_slip_ratio"], ".2f")]
              for r in d["robot_rows"]]
        text += ("\n\nEvery robot at its own mapping, only the hip shape changed (medians over the modes):\n\n"
                 + table(["robot", "hip shape", "modes upright", "modes forward", "median speed m/s", "median CoT",
                          "median slip ratio"], rr))
    return (text + "\n\n" + provenance(run, f"{d['robot']}, duty factor {d['duty_factor']:g}, {d['seconds']:g} s x "
                                         f"{d['seeds']} seeds, every mode"))


def tune_table(run: Run) -> str:
    """The gaits ``cpg-mj tune`` found (measured on the tuning seeds)."""
    d = run.json("tune.json")
    c = d["config"]
    rows = []
    for s in sorted(d["searches"], key=lambda s: (s["speed_mps"], s["mode"])):
        b, v = s["best"], s["best"]["values"]
        rows.append([f"{s['speed_mps']:g}", s["mode"], "yes" if b["feasible"] else "no", fmt(b["cot"], ".3f"),
                     fmt(b["speed_mps"]), fmt(b["slip_ratio"], ".3f"), fmt(v["frequency_hz"], ".2f"),
                     fmt(v["hip_amplitude"], ".3f"), fmt(v["knee_lift"], ".3f"), fmt(v["duty_factor"], ".2f")])
    text = table(["target m/s", "mode", "feasible", "CoT (tuning seeds)", "speed m/s", "slip ratio", "f Hz",
                  "hip rad", "knee rad", "duty"], rows)
    params = (f"{robot_name(c['sim']['robot'])}, CMA-ES, {c['budget']} evaluations per mode and speed x {c['seeds']} "
              f"seeds ({c['seed_base']}..), {c['run_s']:g} s runs, searched: {', '.join(c['params'])}; "
              f"{d['wall_s'] / 60:.1f} min")
    return text + "\n\n" + provenance(run, params)


def tune_feasible_line(run: Run) -> str:
    """How many searches found a feasible gait, and the slip ratios of the gaits found."""
    d = run.json("tune.json")
    best = [s["best"] for s in d["searches"]]
    ok = sum(1 for b in best if b["feasible"])
    slips = [b["slip_ratio"] for b in best if isinstance(b["slip_ratio"], float) and math.isfinite(b["slip_ratio"])]
    c = d["config"]
    return (f"{ok} of {len(best)} searches found a feasible gait with a slip bound of {c['slip_max']:g}; the slip "
            f"ratios of the gaits found span {min(slips):.2f} to {max(slips):.2f}.\n\n"
            + provenance(run, f"{robot_name(c['sim']['robot'])}, {c['budget']} evaluations per mode and speed"))


def matched_table(run: Run) -> str:
    """Each mode at its own gait, per matched speed: CoT with intervals, paired differences, selection."""
    d = run.json("matched.json")
    out = []
    for sp in d["speeds"]:
        sel = sp["selection"]
        rows = []
        for r in sp["rows"]:
            mark = "**selected**" if r["mode"] == sel["selected"] else ("tie" if r["mode"] in sel["tie"] else "")
            dd = r.get("diff_to_best") or [math.nan, math.nan]
            diff = ("-" if r["mode"] == sel["selected"] or not r["eligible"] else
                    f"{dd[0]:+.3f} +- {dd[1]:.3f}" + (" *" if r.get("excludes_zero") else ""))
            rows.append([r["mode"], mark, ci(r["cot"]), ci(r["cot_positive"]), ci(r["cot_electrical"]),
                         ci(r["speed_mps"]), diff, fmt(r["slip_ratio"][0], ".3f"), fmt(r["footfall_error"][0], ".3f"),
                         "yes" if r["eligible"] else "no: " + r["ineligible_because"]])
        out.append(f"**{sp['speed_mps']:g} m/s.** " + (sel["why"] + "." if sel["selected"] else "Nothing eligible.")
                   + "\n\n" + table(["mode", "", "CoT", "positive CoT", "electrical CoT", "speed m/s",
                                      "minus cheapest", "slip", "footfall error", "eligible"], rows))
    seeds = d["seeds"]
    params = (f"{d['robot']}, {d['sim']['seconds']:g} s runs, fresh seeds {seeds[0]}..{seeds[-1]} (tuned on "
              f"{', '.join(map(str, d['tuning_seeds'])) or 'none'}), eligible within {d['speed_tol_mps']:g} m/s, "
              f"heading <= {d['heading_max_deg']:g} deg; * = paired 95% interval excludes 0")
    return "\n\n".join(out) + "\n\n" + provenance(run, params)


def walk_table(run: Run) -> str:
    """The tuned walk held to a walking duty factor: touchdowns per cycle and footfall error per speed."""
    d = run.json("matched.json")
    rows = []
    for sp in d["speeds"]:
        for r in sp["rows"]:
            g = r["gait"]
            rows.append([f"{sp['speed_mps']:g}", r["mode"], fmt(g["duty_factor"], ".2f"),
                         " ".join(fmt(x, ".2f") for x in r["duty_factor"]),
                         " ".join(fmt(x, ".2f") for x in r["touchdowns_per_cycle"]), ci(r["footfall_error"]),
                         ci(r["cot"]), ci(r["speed_mps"]), "yes" if r["eligible"] else "no"])
    seeds = d["seeds"]
    return (table(["speed m/s", "mode", "duty (gait)", "duty measured LF RF LH RH", "touchdowns per cycle LF RF LH RH",
                   "footfall error (cycles)", "CoT", "speed m/s", "eligible"], rows) + "\n\n"
            + provenance(run, f"{d['robot']}, walk tuned with tune.duty_min = 0.75, fresh seeds {seeds[0]}..{seeds[-1]}"))


def ci(pair) -> str:
    """``mean +- half-width`` of a ``[mean, half_width]`` pair."""
    if not pair or not isinstance(pair[0], (int, float)) or math.isnan(pair[0]):
        return "-"
    return f"{pair[0]:.3f} +- {pair[1]:.3f}"


def remove_modes_line(run: Run) -> str:
    """The remove-two-modes check of the scenario suite, in one sentence."""
    d = run.json("remove_modes.json")
    return (f"Removing {' and '.join(d['removed'])} from the study leaves {d['identical']} of the "
            f"{d['thresholds_compared']} thresholds of the other {len(d['modes_fewer'])} modes identical.\n\n"
            + provenance(run, "two full scenario suites of our quadruped compared by experiments/remove_modes.py"))


def fair_headline(run: Run) -> str:
    """The README's lines of the fair comparison: per speed the cheapest eligible mode, tuned
    against the shared mapping."""
    text = (run.path / "comparison.md").read_text() if run.has("comparison.md") else ""
    first = "\n".join(line for line in text.split("\n\n")[0].splitlines() if "| not run |" not in line)
    return first.rstrip() + "\n\n" + provenance(run, f"{run.json('comparison.json')['robot']}, fresh seeds")


def fair_table(run: Run) -> str:
    """Tuned gaits against the shared mapping, the speed envelope and the walk-trot crossing."""
    text = (run.path / "comparison.md").read_text() if run.has("comparison.md") else ""
    return text.rstrip() + "\n\n" + provenance(run, f"{run.json('comparison.json')['robot']}, fresh seeds")


def _feasible(tune: Run, mode: str, speed: float) -> str:
    """Whether the search of ``mode`` at ``speed`` found a gait within its constraints."""
    for srch in tune.json("tune.json")["searches"]:
        if srch["mode"] == mode and math.isclose(srch["speed_mps"], speed):
            return "yes" if srch["best"]["feasible"] else "no"
    return "-"


GO1_STIFF_COLUMNS = ((("matched-go1-stiff", "tune-go1-stiff"),),
                     (("matched-go1-linear", "tune-go1-linear"), ("matched-go1-linear26", "tune-go1-linear26")))
"""Go1's searches with the servo stiffness too, a column each (by hip shape): its (matched
run, tune run) pairs, of one budget and shape, each of some speeds."""
GO1_STIFF_RUNS = tuple(r for col in GO1_STIFF_COLUMNS for pair in col for r in pair)


def budget_table(runs: list[Run]) -> str:
    """Go1's cheapest eligible tuned gait per speed at two budgets (and with the servo
    stiffness searched, at each budget run), each with its slip ratio and whether its search
    met the slip bound, beside the shared mapping's cheapest, and each one's change against
    it."""
    by = {r.name: r for r in runs}
    if not {"matched-go1-full", "tune-go1-full", "fair-go1", "tune-go1"} <= set(by):
        return "No stored runs yet: see the commands above."
    fair = {round(x["speed_mps"], 6): x for x in by["fair-go1"].json("comparison.json")["speeds"]}
    stiff = [c for c in (_stiff_column(by, col) for col in GO1_STIFF_COLUMNS) if c is not None]

    def gait(mode, cot, slip, tune: Run, v) -> str:
        return f"{mode}, {ci(cot)} (slip {slip:.2f}; search within the bound: {_feasible(tune, mode, v)})"

    def cheapest(sp: dict | None, tune: Run, shared: dict | None) -> tuple[str, str]:
        """The cell of a matched speed's selected gait, and its change against ``shared``."""
        if sp is None:
            return "not run", "-"
        row = next((r for r in sp["rows"] if r["mode"] == sp["selection"]["selected"]), None)
        if row is None:
            return "nothing eligible", "-"
        change = "-" if shared is None else f"{row['cot'][0] / shared['cot'][0] - 1:+.1%}"
        return gait(row["mode"], row["cot"], row["slip_ratio"][0], tune, sp["speed_mps"]), change

    rows = []
    for sp in by["matched-go1-full"].json("matched.json")["speeds"]:
        v = round(sp["speed_mps"], 6)
        f = fair.get(v)
        shared = None if f is None else f["shared"]
        full, change = cheapest(sp, by["tune-go1-full"], shared)
        old = "-" if f is None else gait(f["tuned"]["mode"], f["tuned"]["cot"], f["tuned"]["slip_ratio"], by["tune-go1"], v)
        cells = [f"{sp['speed_mps']:g}", full, old]
        for _, _, st in stiff:
            text, c = cheapest(*st.get(v, (None, None)), shared)
            cells.append(text + (f", change {c}" if c != "-" else ""))
        rows.append(cells + ["-" if f is None else f"{shared['mode']}, {ci(shared['cot'])} (slip {shared['slip_ratio']:.2f})",
                             change])
    head = (["speed m/s", "default budget (240): cheapest, CoT", "budget 48: cheapest, CoT"]
            + [f"budget {_budget(t)}, servo stiffness searched too{_shape(t)}" for _, t, _ in stiff]
            + ["shared mapping: cheapest, CoT", "change (default budget)"])
    shown = [by["matched-go1-full"]] + [m for ms, _, _ in stiff for m in ms]
    again = _shared_again(by, fair, stiff)
    return (table(head, rows) + ("\n\n" + again if again else "") + "\n\n"
            + "\n\n".join(provenance(r, "go1, fresh seeds") for r in shown + ([by["matched-go1-shared"]] if again
                                                                                else [])))


def _shared_again(by: dict, fair: dict, stiff: list) -> str:
    """The shared mapping made and evaluated again (``matched-go1-shared``): its cheapest
    eligible mode per speed beside the stored one, and each stiffness search's change
    against it."""
    if "matched-go1-shared" not in by:
        return ""
    parts, changes = [], []
    for sp in by["matched-go1-shared"].json("matched.json")["speeds"]:
        v = round(sp["speed_mps"], 6)
        row = next((r for r in sp["rows"] if r["mode"] == sp["selection"]["selected"]), None)
        old = fair.get(v, {}).get("shared")
        if row is None:
            parts.append(f"{v:g} m/s nothing eligible")
            continue
        parts.append(f"{v:g} m/s {row['mode']} {ci(row['cot'])}"
                     + (f" (stored: {old['mode']} {ci(old['cot'])})" if old else ""))
        for _, t, st in stiff:
            got = st.get(v, (None,))[0]
            best = None if got is None else next((r for r in got["rows"] if r["mode"] == got["selection"]["selected"]),
                                                 None)
            if best is not None:
                changes.append(f"servo stiffness searched{_shape(t)}, {v:g} m/s: {best['mode']} "
                               f"{best['cot'][0] / row['cot'][0] - 1:+.1%}")
    return ("The shared mapping made again (its frequency line search) and evaluated at a later commit, cheapest "
            f"eligible: {'; '.join(parts)}. Against it: {'; '.join(changes) or 'no stiffness search at these speeds'}.")


def _stiff_column(by: dict, col) -> tuple | None:
    """A stiffness column's stored matched runs, its first tune run, and ``{speed:
    (matched speed, its tune run)}``; None if none of its runs is stored."""
    pairs = [(by[m], by[t]) for m, t in col if {m, t} <= set(by)]
    if not pairs:
        return None
    st = {round(x["speed_mps"], 6): (x, t) for m, t in pairs for x in m.json("matched.json")["speeds"]}
    return [m for m, _ in pairs], pairs[0][1], st


def _budget(tune: Run) -> str:
    """A tune run's evaluations per mode and speed."""
    return f"{tune.json('tune.json')['config']['budget']:g}"


def _shape(tune: Run) -> str:
    """', linear hip' for a tune run of a hip shape other than the default, else ''."""
    shape = tune.json("tune.json")["config"]["sim"]["mapping"].get("shape", "warped")
    return "" if shape == "warped" else f", {shape} hip"


def cli_reference() -> str:
    """Every subcommand of ``cpg_mj.cli.build_parser()`` with its flags, as Markdown."""
    import argparse

    from cpg_mj.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in sub._choices_actions}
    out = [table(["command", "what it does"], [[f"[`{n}`](#cpg-mj-{n})", helps.get(n, "")] for n in sub.choices])]
    for name, p in sub.choices.items():
        what = helps.get(name) or ""
        out.append(f"### cpg-mj {name}\n\n{what[:1].upper() + what[1:]}.")
        exclusive = [g for g in p._mutually_exclusive_groups if g.required]
        for group in p._action_groups:
            rows = []
            for a in group._group_actions:
                if isinstance(a, argparse._HelpAction):
                    continue
                flags = ", ".join(f"`{s}`" for s in a.option_strings) or f"`{a.dest}`"
                if a.nargs == 0:
                    arg = ""
                elif a.choices:
                    arg = "`" + "\\|".join(str(c) for c in a.choices) + "`"
                else:
                    arg = f"`{a.metavar or a.dest.upper()}`" + (" ..." if a.nargs in ("*", "+") else "")
                notes = []
                text = (a.help or "").replace("|", "\\|")
                if a.required and a.nargs not in ("*", "?"):
                    notes.append("required")
                if any(a in g._group_actions for g in exclusive):
                    notes.append("one of " + " / ".join(f"`{x.option_strings[0]}`" for g in exclusive
                                                          if a in g._group_actions for x in g._group_actions))
                if isinstance(a, argparse._AppendAction) and "repeatable" not in text:
                    notes.append("repeatable")
                if a.default not in (None, False, [], argparse.SUPPRESS) and a.nargs != 0:
                    shown = {str(a.default)} | ({f"{a.default:g}"} if isinstance(a.default, float) else set())
                    if not any(x in text for x in shown):
                        notes.append(f"default `{a.default}`")
                rows.append([flags, arg, text + (f" ({'; '.join(notes)})" if notes else "")])
            if rows:
                title = group.title if group.title not in ("options", "optional arguments") else ""
                out.append((f"{title[0].upper() + title[1:]}:\n\n" if title else "")
                           + table(["flag", "value", "meaning"], rows))
    return "\n\n".join(out)


def config_keys() -> str:
    """Every setting of the configuration by its dotted key, with its default."""
    from cpg_mj.selection.config import KEYS, EvalConfig

    cfg = EvalConfig()
    owners = {"sim": cfg.sim, "eval": cfg, "cpg": cfg.sim.cpg, "weights": cfg.weights}
    what = {"sim": "the run and the robot's physics (`SimConfig`)", "eval": "the evaluation (`EvalConfig`)",
            "cpg": "the network (`CPGParams`)", "mapping": "the leg mapping (`LegMapping`)",
            "weights": "score weights (`Weights`)"}
    special = {"robot": "`quadruped`", "modes": "the paper's 8", "constraints": "none (the paper's)",
               "scenarios": "none (flat ground only)", "scenario_weights": "1 each"}
    rows = []
    for key, k in KEYS.items():
        if key in special:
            default = special[key]
        elif k.owner == "mapping":
            default = "the robot's `[mapping]`"
        else:
            v = getattr(owners[k.owner], k.field)
            v = list(v) if isinstance(v, tuple) else v
            default = "none" if v is None else f"`{json.dumps(v) if isinstance(v, list) else v}`"
        rows.append([f"`{key}`", default, what[k.owner]])
    return table(["key", "default", "part"], rows)


BOUNDS = (
    ("`seconds`, `--seconds`", "cpg_mj.sim.config", "MAX_SECONDS", "at most {} s of simulated time"),
    ("`frequency_hz`, `--frequency`", "cpg_mj.sim.config", "MAX_FREQUENCY_HZ", "at most {} Hz"),
    ("`control_hz`", "cpg_mj.sim.config", "MAX_CONTROL_HZ", "at most {} Hz"),
    ("`seeds`, `--seeds`", "cpg_mj.selection.config", "MAX_SEEDS", "at most {} seeds per mode"),
    ("`settle_cycles`", "cpg_mj.sim.config", "MAX_SETTLE_CYCLES", "at most {} gait cycles"),
    ("`friction`", "cpg_mj.sim.config", "MAX_FRICTION", "at most {}"),
    ("`added_mass_kg`", "cpg_mj.sim.config", "MAX_ADDED_MASS_KG", "at most {} kg"),
    ("`switch_blend_cycles`", "cpg_mj.sim.config", "MAX_BLEND_CYCLES", "at most {} gait cycles"),
    ("`hip_radius_cap`", "cpg_mj.sim.config", "MAX_HIP_RADIUS_CAP", "at most {} times the limit cycle's mean radius"),
    ("network work of one simulation", "cpg_mj.sim.config", "MAX_NETWORK_STEPS",
     "at most {} RK4 steps, settling plus the run"),
    ("settling the network", "cpg_mj.sim.config", "MAX_SETTLE_STEPS", "at most {} RK4 steps"),
    ("`cpg.dt` against the control step", "cpg_mj.sim.config", "MAX_CPG_SUBSTEPS",
     "at most {} RK4 steps per control step"),
    ("`signals --steps`", "cpg_mj.cli.options", "MAX_SIGNAL_STEPS", "at most {} steps"),
    ("a sweep grid", "cpg_mj.scale.grid", "MAX_POINTS", "at most {} points"),
    ("designer constraints", "cpg_mj.network.constraints", "MAX_N", "at most n = {} CPGs"),
    ("modes a constraints file admits", "cpg_mj.network.constraints", "MAX_FOUND", "at most {} matrices"),
    ("any TOML input file", "cpg_mj.util.io", "MAX_INPUT_BYTES", "at most {} bytes"),
    ("nesting of any input file", "cpg_mj.util.io", "MAX_DEPTH", "at most {} levels"),
    ("values in any input file", "cpg_mj.util.io", "MAX_ITEMS", "at most {}"),
)
"""The bounds the docs state, each read from the constant that enforces it."""


def config_bounds() -> str:
    import importlib

    rows = []
    for what, module, name, text in BOUNDS:
        v = getattr(importlib.import_module(module), name)
        shown = f"{v:,}" if isinstance(v, int) else f"{v:g}"
        rows.append([what, text.format(shown), f"`{module}.{name}`"])
    return table(["value", "bound", "enforced by"], rows)


def scenario_levels() -> str:
    """The levels each scenario tries, read from the scenario module."""
    from cpg_mj.studies import scenarios as sc
    from cpg_mj.studies import speedrange as sr

    def vals(v, unit=""):
        return ", ".join(f"{x:g}" for x in v) + unit

    def axis(a, scale=1.0, unit=""):
        return (f"{a.level(a.start) * scale:.3g} to {a.level(a.limit) * scale:.3g}{unit}, "
                f"to {a.resolution * scale:g}{unit}")

    from cpg_mj.studies import pushes

    rough = sc.rough_axis(__import__("cpg_mj").get_robot("quadruped"))
    rule = f"upright, and forward at >= {sc.PASS_SPEED_FRACTION:g} of the mode's flat speed"
    rows = [["push", axis(sc.PUSH_AXIS, unit=" m/s") + f", {', '.join(pushes.DIRECTIONS)}, {pushes.PHASES} phases",
             f"more than half the phases: {rule} over the last {pushes.RESUME_WINDOW_S:g} s"],
            ["friction", axis(sc.FRICTION_AXIS) + " (friction coefficient)", rule],
            ["slope", axis(sc.SLOPE_AXIS, unit=" deg") + ", up and down", rule],
            ["rough", axis(rough, unit=" m") + " on our quadruped (up to half the hip height)", rule],
            ["payload", axis(sc.PAYLOAD_AXIS) + " x the robot's mass", rule],
            ["speed range", vals(sr.FREQUENCIES_HZ, " Hz") + f", {sr.SECONDS:g} s runs", "upright in every seed"]]
    return (table(["scenario", "searched", "a level holds when"], rows)
            + f"\n\nFriction, slope, rough and payload runs last {sc.SCENARIO_SECONDS:g} s (every seed must pass); "
            f"pushes come after {pushes.SETTLE_S:g} s plus k/{pushes.PHASES} of a gait cycle, the same for "
            f"every mode, and the run goes on {pushes.PUSH_AFTER_S:g} s.")


def robot_schema() -> str:
    """The description-file schema: the literal block of ``cpg_mj.robots.description``'s docstring."""
    import textwrap

    from cpg_mj.robots import description

    doc = description.__doc__ or ""
    if "The schema::" not in doc:
        raise AttributeError("cpg_mj.robots.description's docstring has no 'The schema::' block")
    lines = doc.split("The schema::", 1)[1].splitlines()[1:]
    block = []
    for line in lines:
        if line.strip() and not line.startswith(" "):
            break
        block.append(line)
    return "```toml\n" + textwrap.dedent("\n".join(block)).strip("\n") + "\n```"


def score_terms() -> str:
    """The score terms with the constants of the scoring module and the default weights."""
    from cpg_mj.selection import terms as sc
    from cpg_mj.selection.scoring import Weights

    w = Weights()
    formulas = {
        "stability": f"Gaussian tolerance on the RMS tilt sqrt(roll^2 + pitch^2): 1 up to {sc.TILT_FREE_DEG:g} deg, "
                     f"{sc.TILT_VALUE_AT_MARGIN:g} at {sc.TILT_FREE_DEG + sc.TILT_MARGIN_DEG:g} deg; times "
                     f"clip((min torso_up - {sc.UP_FLOOR:g}) / {1 - sc.UP_FLOOR:g})",
        "energy": f"1 / (1 + CoT / {sc.COT_REF:g}); 0 when not advancing (CoT infinite)",
        "speed": f"v / (v + {sc.SPEED_REF_MPS:g} m/s); 0 when not advancing",
        "gait": f"1 - footfall error / {sc.GAIT_ERROR_ZERO_CYCLES:g} cycles (the feet's touchdown lags), clipped to [0, 1]",
    }
    rows = [[f"`{t}`", formulas.get(t, "-"), f"{getattr(w, t):g}"] for t in sc.TERMS]
    return table(["term", "in [0, 1]", "default weight"], rows)


# ----------------------------------------------------------------------------- the blocks
@dataclass(frozen=True)
class Block:
    """A generated block: the stored runs it reads, how to make each, and its renderer."""

    render: Callable
    runs: tuple[str, ...] = ()
    commands: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()  # result files a stored run must hold (besides manifest.json)
    many: bool = False  # render takes the list of the runs that are stored


def drive_block(name: str, args: str, render: Callable = drive_table) -> Block:
    """The block of a stored ``cpg-mj drive ARGS`` run named ``name`` (its ``drive.json``)."""
    return Block(render, (name,), (" ".join(x for x in ("cpg-mj drive", args, "--out DIR") if x),), ("drive.json",))


EVALUATE = "cpg-mj evaluate --no-video --out DIR"
SCENARIOS = "cpg-mj evaluate --scenario all --no-video --out DIR"
PAPER = "cpg-mj paper --out DIR"
ROBOT_RUNS = ("robot-quadruped", "robot-go1", "robot-mini-cheetah")
MATCHED = "cpg-mj tune --out T && cpg-mj evaluate --gaits T/gaits.toml --out DIR"
GO1_TUNE = "cpg-mj tune --robot go1 --set tune.slip_max=0.25 --out DIR"
GO1_STIFF = ("cpg-mj tune --robot go1 --speeds 0.4 --params hip_amplitude,knee_lift,duty_factor,frequency_hz,"
             "stiffness_scale --set tune.slip_max=0.25 --out DIR")
GO1_EVAL = "cpg-mj evaluate --robot go1 --gaits T/gaits.toml --no-video --out DIR"
GO1_LINEAR26 = GO1_STIFF.replace("--speeds 0.4", "--speeds 0.2,0.6").replace("--out", "--set mapping.shape=linear --out")
FAIR = "python experiments/fair_comparison.py --tuned MT MF --shared MS --out DIR (see docs/gaits.md)"

BLOCKS: dict[str, Block] = {
    "headline": Block(headline, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "evaluate-scores": Block(evaluate_scores, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "evaluate-decision": Block(evaluate_decision, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "evaluate-energy": Block(evaluate_energy, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "evaluate-footfalls": Block(evaluate_footfalls, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "evaluate-gait": Block(evaluate_gait, ("evaluate",), (EVALUATE,), ("scores.json",)),
    "scenarios-robustness": Block(robustness, ("scenarios",), (SCENARIOS,), ("robustness.json",)),
    "scenarios-speed-range": Block(speed_range, ("scenarios",), (SCENARIOS,), ("speed_range.json",)),
    "paper-table3": Block(paper_table3, ("paper",), (PAPER,), ("table3_modes.json",)),
    "paper-steady-state": Block(paper_steady_state, ("paper",), (PAPER,), ("summary.json",)),
    "paper-relock": Block(paper_relock, ("paper",), (PAPER,), ("summary.json",)),
    "dead-zone-readings": Block(dead_zone_readings, ("dead-zone",), ("python experiments/dead_zone.py --out DIR",),
                                ("dead_zone.json",)),
    "dead-zone-grid": Block(dead_zone_grid, ("dead-zone",), ("python experiments/dead_zone.py --out DIR",),
                                ("dead_zone.json",)),
    "robots-derived": Block(robots_derived, ("robots",), ("cpg-mj robots --json > DIR/robots.json",),
                            ("robots.json",)),
    "robots-modes": Block(robot_modes, ROBOT_RUNS, tuple(
        f"cpg-mj evaluate --robot {r.removeprefix('robot-')} --seconds 10 --seeds 2 --no-video --out DIR"
        for r in ROBOT_RUNS),
        ("scores.json",), many=True),
    "sweep-example": Block(sweep_table, ("sweep-example",),
                           ("cpg-mj sweep --grid experiments/sweep_example.toml --out DIR",), ("summary.json", "sweep.json")),
    "transitions": Block(transitions_table, ("transitions",), ("cpg-mj transitions --out DIR",), ("transitions.json",)),
    "drive-speed-step": drive_block("drive-speed-step", "--course speed-step --seeds 10", drive_seeds_table),
    "drive-climb": drive_block("drive-climb", "--course climb --seeds 10", drive_seeds_table),
    "drive-switches": Block(switch_study_line, ("drive-switches",),
                            ("python experiments/drive_study.py --robot quadruped --only switches --blend 1 --out DIR",),
                            ("drive_study.json",)),
    "drive-switches-go1": Block(switch_study_line, ("drive-switches-go1",),
                                ("python experiments/drive_study.py --robot go1 --modes "
                                 "bound,mode3,walk,trot,mode2,mode1,gallop,mode4 --ground-build seamless --only switches "
                                 "--blend 1 --out DIR",), ("drive_study.json",)),
    "drive-study": Block(merged_study_table, ("drive-study", "drive-ramp", "drive-ground-03"),
                         ("python experiments/drive_study.py --robot quadruped --out DIR",
                          "python experiments/drive_study.py --robot quadruped --only ground --ground-speeds 0.2,0.3,0.4 "
                          "--levels slope_up=12,13,14,15,16 --out DIR",
                          "python experiments/drive_study.py --robot quadruped --only ground --ground-speeds 0.3 --out DIR"),
                         ("drive_study.json",), many=True),
    "drive-study-go1": Block(merged_study_table, ("drive-study-go1", "drive-ramp-go1"),
                             ("python experiments/drive_study.py --robot go1 --data D --ground-build seamless --out DIR",
                              "python experiments/drive_study.py --robot go1 --data D --ground-build seamless --only "
                              "ground --levels slope_up=13,14,15 --out DIR"),
                             ("drive_study.json",), many=True),
    "drive-ramp": Block(ramp_table, ("drive-ramp", "drive-study"),
                        ("python experiments/drive_study.py --robot quadruped --only ground --ground-speeds 0.2,0.3,0.4 "
                         "--levels slope_up=12,13,14,15,16 --out DIR",
                         "python experiments/drive_study.py --robot quadruped --out DIR"), many=True),
    "drive-go1-climb": drive_block("drive-go1-climb", "--robot go1 --course climb --seeds 10", drive_seeds_table),
    "drive-go1-speed-step": drive_block("drive-go1-speed-step", "--robot go1 --course speed-step --seeds 10",
                                        drive_seeds_table),
    "drive-go1-climb-instant": drive_block("drive-go1-climb-instant",
                                           "--robot go1 --course climb --seeds 10 --blend 0 --data D",
                                           drive_seeds_table),
    "drive-gentle-climb": drive_block("drive-gentle-climb", "--course gentle-climb"),
    "drive-go1-gentle-climb": drive_block("drive-go1-gentle-climb", "--robot go1 --course gentle-climb"),
    "drive-go1-default": drive_block("drive-go1-default", "--robot go1"),
    "drive-default": drive_block("drive-default", ""),
    "bench": Block(bench_table, ("bench",), ("cpg-mj bench --json > DIR/bench.json",), ("bench.json",)),
    "study-times": Block(study_times_table, ("bench-studies",),
                         ("cpg-mj bench --json --sizes 32 --commands all > DIR/bench.json",), ("bench.json",),
                         many=True),
    "bench-scale": Block(scale_table, ("bench-scale",), ("cpg-mj bench --json --scale > DIR/bench.json",),
                         ("bench.json",)),
    "convergence": Block(convergence_table, ("convergence",),
                         ("python experiments/convergence.py --json DIR/convergence.json",), ("convergence.json",)),
    "mapping-shapes": Block(mapping_shapes_table, ("mapping-shapes",),
                            ("python experiments/mapping_shapes.py --shapes sine,warped,linear --robots quadruped,dmc-quadruped,go1,go2,"
                             "mini-cheetah,spot --json DIR/mapping_shapes.json",),
                            ("mapping_shapes.json",)),
    "tune-quadruped": Block(tune_table, ("tune-quadruped",), ("cpg-mj tune --out DIR",), ("tune.json",)),
    "matched-quadruped": Block(matched_table, ("matched-quadruped",), (MATCHED,), ("matched.json",)),
    "scenarios-remove-modes": Block(remove_modes_line, ("remove-modes",),
                                    ("python experiments/remove_modes.py A B --out DIR (see its docstring)",),
                                    ("remove_modes.json",)),
    "fair-headline": Block(fair_headline, ("fair-quadruped",), (FAIR,), ("comparison.json",)),
    "fair-quadruped": Block(fair_table, ("fair-quadruped",), (FAIR,), ("comparison.json",)),
    "fair-quadruped-warped": Block(fair_headline, ("fair-quadruped-warped",), (FAIR,), ("comparison.json",)),
    "matched-walk": Block(walk_table, ("matched-walk",),
                          ("cpg-mj tune --modes walk --set tune.duty_min=0.75 --out T && "
                           "cpg-mj evaluate --gaits T/gaits.toml --no-video --out DIR",), ("matched.json",)),
    "tune-go1": Block(tune_table, ("tune-go1",), ("cpg-mj tune --robot go1 --budget 48 --set tune.slip_max=0.25 --out DIR",),
                      ("tune.json",)),
    "tune-go1-slip": Block(tune_feasible_line, ("tune-go1-slip01",), ("cpg-mj tune --robot go1 --budget 96 --out DIR",),
                           ("tune.json",)),
    "matched-go1": Block(matched_table, ("matched-go1",), (MATCHED.replace("evaluate", "evaluate --robot go1"),),
                         ("matched.json",)),
    "fair-go1": Block(fair_table, ("fair-go1",), (FAIR,), ("comparison.json",)),
    "go1-budget": Block(budget_table, ("matched-go1-full", "tune-go1-full", "fair-go1", "tune-go1",
                                       *GO1_STIFF_RUNS, "matched-go1-shared"),
                        (GO1_TUNE.replace("DIR", "T") + " && " + GO1_EVAL, GO1_TUNE, FAIR,
                         "cpg-mj tune --robot go1 --budget 48 --set tune.slip_max=0.25 --out DIR",
                         GO1_STIFF.replace("DIR", "T") + " && " + GO1_EVAL, GO1_STIFF,
                         GO1_STIFF.replace("--out", "--set mapping.shape=linear --out").replace("DIR", "T") + " && "
                         + GO1_EVAL, GO1_STIFF.replace("--out", "--set mapping.shape=linear --out"),
                         GO1_LINEAR26.replace("DIR", "T") + " && " + GO1_EVAL, GO1_LINEAR26,
                         "cpg-mj tune --robot go1 --params frequency_hz --budget 48 --set mapping.shape=sine "
                         "--set tune.slip_max=10 --out T && " + GO1_EVAL),
                        many=True),
    "cli-reference": Block(cli_reference),
    "config-keys": Block(config_keys),
    "config-bounds": Block(config_bounds),
    "scenario-levels": Block(scenario_levels),
    "score-terms": Block(score_terms),
    "robot-schema": Block(robot_schema),
}
"""Every generated block by the NAME of its markers."""


def placeholder(run: str, command: str) -> str:
    return (f"No stored run yet: run `{command}` and store it with "
            f"`python experiments/make_docs.py --store DIR {run}`.")


def render_block(name: str, root: Path) -> str:
    if name not in BLOCKS:
        raise DocsError(f"unknown generated block {name!r} (known: {', '.join(BLOCKS)})")
    b = BLOCKS[name]
    if not b.runs:
        try:
            return b.render()
        except (ImportError, AttributeError) as e:
            raise DocsError(f"block {name}: the package no longer has what it documents ({e})") from None
    stored = [Run(r, root / RESULTS / r) for r in b.runs]
    def complete(r: Run) -> bool:
        return all(r.has(f) for f in ("manifest.json",) + b.needs)

    present = [r for r in stored if complete(r)]
    missing = [placeholder(r.name, c) for r, c in zip(stored, b.commands) if not complete(r)]
    if not present:
        return "\n\n".join(missing)
    try:
        text = b.render(present) if b.many else b.render(present[0])
    except (KeyError, TypeError, IndexError, ValueError) as e:
        raise DocsError(f"block {name}: the stored run does not hold what it needs ({type(e).__name__}: {e})") from None
    return text + ("\n\n" + "\n\n".join(missing) if missing else "")


def regenerate(text: str, root: Path, where: str) -> str:
    """The page with every generated block rewritten."""
    names = _OPEN.findall(text)
    found = [m.group("name") for m in _BLOCK.finditer(text)]
    if names != found:
        lost = [n for n in names if n not in found] or names
        raise DocsError(f"{where}: <!-- generated:{lost[0]} --> has no matching <!-- end:{lost[0]} -->")
    return _BLOCK.sub(lambda m: m.group(1) + render_block(m.group("name"), root).rstrip("\n") + "\n" + m.group(4),
                      text)


def pages(root: Path) -> list[Path]:
    out = []
    for pattern in PAGES:
        out += sorted(root.glob(pattern))
    return out


def build(root: Path) -> dict[Path, tuple[str, str]]:
    """Every page that holds a generated block: its text now, and regenerated."""
    out = {}
    for p in pages(root):
        old = p.read_text()
        if "<!-- generated:" in old:
            out[p] = (old, regenerate(old, root, str(p.relative_to(root))))
    return out


# ----------------------------------------------------------------------------- storing a run
def machine() -> dict:
    """CPU model, core count and operating system of this machine."""
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu or platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "system": f"{platform.system()} {platform.machine()}"}


def _repo_commit(root: Path) -> str | None:
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


KNOWN_COMMANDS = {"paper": "cpg-mj paper"}
"""Commands a run records by name only, as the user typed them."""


def _load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise DocsError(f"{path}: unreadable ({e})") from None


def store(run_dir: Path, name: str, root: Path, command: str | None = None, extra: tuple[str, ...] = ()) -> Path:
    """Copy a run folder's JSON files (and ``extra`` files) into docs/results/NAME.

    The stored ``manifest.json`` is the run's own, completed with what it lacks (date,
    versions, commit, machine, command); ``added_when_stored`` names the fields added.
    """
    if not re.fullmatch(r"[a-z0-9][a-z0-9_.-]*", name):
        raise DocsError(f"store name must be lower-case letters, digits, - _ . ; got {name!r}")
    if not run_dir.is_dir():
        raise DocsError(f"{run_dir} is not a folder")
    files = sorted(p for p in run_dir.glob("*.json") if p.name != "manifest.json")
    if not files:
        raise DocsError(f"{run_dir} holds no JSON result file")
    files += [run_dir / e for e in extra]
    for f in files:
        if not f.is_file():
            raise DocsError(f"{f} does not exist")
    size = sum(f.stat().st_size for f in files)
    if size > STORE_LIMIT_BYTES:
        raise DocsError(f"{run_dir}: {size} bytes of results, more than {STORE_LIMIT_BYTES}: store fewer files")
    man_path = run_dir / "manifest.json"
    man = _load(man_path) if man_path.is_file() else {}
    if not isinstance(man, dict) or man.get("status", "complete") != "complete":
        raise DocsError(f"{man_path}: the run did not complete (status {man.get('status') if isinstance(man, dict) else '?'})")
    docs = [d for d in (_load(f) for f in files if f.suffix == ".json") if isinstance(d, dict)]
    added = []

    def fill(key, value):
        if man.get(key) in (None, "", [], {}) and value not in (None, "", [], {}):
            man[key] = value
            added.append(key)

    def first(key, kind):
        return next((d[key] for d in docs if isinstance(d.get(key), kind) and d[key]), None)

    from cpg_mj.output.provenance import versions

    stamp = man_path if man_path.is_file() else files[0]
    fill("created", datetime.datetime.fromtimestamp(stamp.stat().st_mtime).isoformat(timespec="seconds"))
    fill("versions", first("versions", dict) or versions())
    fill("git_commit", first("git_commit", str) or _repo_commit(root))
    if command is not None:
        man["command"] = command
    elif isinstance(man.get("command"), str) and man["command"] in KNOWN_COMMANDS:  # `cpg-mj paper` records only its name
        man["command"] = KNOWN_COMMANDS[man["command"]]
        added.append("command")
    else:
        fill("command", first("command", (list, str)))
    if not man.get("command"):
        raise DocsError(f"{run_dir}: the run records no command: give it with --command \"...\"")
    fill("machine", machine())
    man["added_when_stored"] = added
    man["stored_files"] = [f.relative_to(run_dir).as_posix() for f in files]
    dest = root / RESULTS / name
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for f in files:
        target = dest / f.relative_to(run_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, target)
    io.write_json(dest / "manifest.json", man)
    return dest


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 naming each page that is stale")
    p.add_argument("--store", nargs=2, metavar=("DIR", "NAME"),
                   help="copy a run folder's JSON results into docs/results/NAME, then regenerate")
    p.add_argument("--command", default=None, help="with --store: the command that made the run, if it records none")
    p.add_argument("--with", dest="extra", action="append", default=[], metavar="FILE",
                   help="with --store: also keep this file of the run (a plot the docs embed); repeatable")
    p.add_argument("--root", type=Path, default=ROOT, help="repository root (default: this checkout)")
    a = p.parse_args(argv)
    root = a.root.resolve()
    try:
        if a.store:
            dest = store(Path(a.store[0]), a.store[1], root, a.command, tuple(a.extra))
            print(f"stored {a.store[0]} as {dest.relative_to(root)}")
        result = build(root)
    except DocsError as e:
        print(f"make_docs: error: {e}", file=sys.stderr)
        return 2
    stale = [p for p, (old, new) in result.items() if old != new]
    if a.check:
        if stale:
            print("stale: " + ", ".join(str(p.relative_to(root)) for p in stale)
                  + " (run python experiments/make_docs.py)")
            return 1
        return 0
    for path in stale:
        io.write_text(path, result[path][1])
        print(f"wrote {path.relative_to(root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
