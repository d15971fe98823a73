"""Cost of transport against speed and Froude number, per mode, from a gait-frequency sweep.

Each mode runs at every gait frequency of :data:`FREQUENCIES_HZ` (one batch per
frequency: every mode x seed), so each mode traces a curve of mean forward speed against
cost of transport (absolute mechanical, positive, electrical; :mod:`cpg_mj.robots.motor`) and
Froude number ``v^2 / (g l)`` (l the hip height). From the curves (:func:`speed_range`):

* each mode's minimum CoT and the speed where it occurs (over the frequencies tried);
* the fastest mean speed each mode reaches (upright in every seed);
* the *crossings*: the speeds at which one mode's CoT-speed curve (its points sorted by
  speed, linear between them, over the speeds both modes reach) crosses another's, with
  their Froude number and which mode is cheaper below and above. Where a mode's speed
  does not rise with frequency (bound above 3 Hz) this is an approximation.

Animals switch from walk to trot near Froude 0.35 (horses: Griffin, Main and Farley 2004,
J Exp Biol 207:4215); :func:`walk_trot_crossing` gives where our robot's walk and trot
curves cross, for comparison. The returned dict is plain data (JSON-safe via
:func:`cpg_mj.util.io.json_safe`), meant to be read by a live selector.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from cpg_mj.metrics.physics import G
from cpg_mj.output.plots import plt, save_figure
from cpg_mj.selection.config import EvalConfig
from cpg_mj.selection.evaluation import evaluate_modes

FREQUENCIES_HZ = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
"""Gait frequencies swept, Hz."""

SECONDS = 8.0
"""Length of each run, s (metrics from 2 s)."""

BIOLOGICAL_WALK_TROT_FROUDE = 0.35
"""Walk-trot transition of horses (Griffin et al. 2004)."""


def _crossings(a: list[dict], b: list[dict], key: str) -> list[tuple[float, bool]]:
    """Speeds where the CoT(speed) curves of two modes cross (linear interpolation), each
    with whether ``a`` is the cheaper one just below the crossing."""
    pa = sorted((p["speed_mps"], p[key]) for p in a if p["upright"] and math.isfinite(p[key]))
    pb = sorted((p["speed_mps"], p[key]) for p in b if p["upright"] and math.isfinite(p[key]))
    if len(pa) < 2 or len(pb) < 2:
        return []
    lo, hi = max(pa[0][0], pb[0][0]), min(pa[-1][0], pb[-1][0])
    if hi <= lo:
        return []
    v = np.linspace(lo, hi, 400)
    d = np.interp(v, *zip(*pa)) - np.interp(v, *zip(*pb))
    idx = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)
    return [(float(v[i] - d[i] * (v[i + 1] - v[i]) / (d[i + 1] - d[i])), bool(d[i] < 0)) for i in idx]


def speed_range(cfg: EvalConfig, frequencies=FREQUENCIES_HZ, seconds: float = SECONDS, nthread: int = 0,
                key: str = "cot") -> dict:
    """The CoT-speed curves of every mode of ``cfg`` over ``frequencies``.

    Returns:
        ``{"frequencies_hz", "hip_height_m", "energy": key, "curves": {mode: [point]},
        "min_cot": {mode: {"cot", "speed_mps", "froude", "frequency_hz"}},
        "fastest": {mode: {"speed_mps", "froude", "frequency_hz"}},
        "crossings": [{"modes": [a, b], "speed_mps", "froude"}],
        "walk_trot": {...} or None}``; a point is ``{"frequency_hz", "speed_mps",
        "speed_ci95", "froude", "cot", "cot_positive", "cot_electrical", "upright"}``
        (means over seeds).
    """
    curves: dict[str, list[dict]] = {m.name: [] for m in cfg.modes}
    hip = None
    for f in frequencies:
        c = cfg.replace(frequency_hz=float(f), seconds=float(seconds))
        res = evaluate_modes(c, progress=False, nthread=nthread)
        for row in res.table:
            if hip is None:
                hip = float(next(iter(next(iter(res.recordings.values())).values())).hip_height)
            v = row["forward_speed_mps"]
            curves[row["name"]].append({
                "frequency_hz": float(f), "speed_mps": v, "speed_ci95": row["ci95"]["forward_speed_mps"],
                "froude": v * v / (G * hip) if math.isfinite(v) else math.nan,
                "cot": row["cost_of_transport"], "cot_positive": row["cot_positive"],
                "cot_electrical": row["cot_electrical"], "upright": bool(row["upright"]),
            })
    min_cot, fastest = {}, {}
    for name, pts in curves.items():
        ok = [p for p in pts if p["upright"] and math.isfinite(p[key]) and p["speed_mps"] > 0]
        if ok:
            b = min(ok, key=lambda p: p[key])
            min_cot[name] = {"cot": b[key], "speed_mps": b["speed_mps"], "froude": b["froude"],
                             "frequency_hz": b["frequency_hz"]}
            fz = max(ok, key=lambda p: p["speed_mps"])
            fastest[name] = {"speed_mps": fz["speed_mps"], "froude": fz["froude"], "frequency_hz": fz["frequency_hz"]}
        else:
            min_cot[name] = None
            fastest[name] = None
    crossings = []
    for a, b in itertools.combinations(curves, 2):
        for v, a_below in _crossings(curves[a], curves[b], key):
            crossings.append({"modes": [a, b], "speed_mps": v, "froude": v * v / (G * hip),
                              "cheaper_below": a if a_below else b, "cheaper_above": b if a_below else a})
    crossings.sort(key=lambda c: c["speed_mps"])
    wt = [c for c in crossings if set(c["modes"]) == {"walk", "trot"}]
    return {"frequencies_hz": list(map(float, frequencies)), "hip_height_m": hip, "energy": key, "curves": curves,
            "min_cot": min_cot, "fastest": fastest, "crossings": crossings,
            "walk_trot": ({"crossings": wt, "biological_froude": BIOLOGICAL_WALK_TROT_FROUDE} if
                          {"walk", "trot"} <= set(curves) else None)}


def speed_table(data: dict) -> str:
    """Per mode: minimum CoT and its speed, the fastest speed (Markdown), then the crossings."""
    lines = ["| mode | min CoT | at m/s (Froude) | fastest m/s (Froude) |", "|---|---|---|---|"]
    for name in data["curves"]:
        mc, fz = data["min_cot"][name], data["fastest"][name]
        if mc is None:
            lines.append(f"| {name} | - | - | - |")
            continue
        lines.append(f"| {name} | {mc['cot']:.2f} | {mc['speed_mps']:.3f} ({mc['froude']:.3f}) | "
                     f"{fz['speed_mps']:.3f} ({fz['froude']:.3f}) |")
    cr = ", ".join(f"{'/'.join(c['modes'])} at {c['speed_mps']:.3f} m/s (Fr {c['froude']:.3f})"
                   for c in data["crossings"])
    wt = walk_trot_crossing(data)
    wtt = ("; ".join(f"{c['speed_mps']:.3f} m/s, Froude {c['froude']:.3f} ({c['cheaper_below']} cheaper below, "
                     f"{c['cheaper_above']} above)" for c in wt) or "none in the range") \
        if data.get("walk_trot") else "walk or trot not evaluated"
    return "\n".join(lines) + f"\n\ncrossings: {cr or 'none'}\nwalk-trot crossing: {wtt} " \
        f"(horses: Froude {BIOLOGICAL_WALK_TROT_FROUDE})"


def walk_trot_crossing(data: dict) -> list[dict]:
    """The walk-trot crossings of :func:`speed_range`'s data (may be empty)."""
    return [] if not data.get("walk_trot") else list(data["walk_trot"]["crossings"])


def plot(data: dict, path) -> None:
    """CoT against speed (one line per mode) and against Froude number, one PNG."""
    key = data["energy"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for name, pts in data["curves"].items():
        ok = [p for p in pts if p["upright"] and math.isfinite(p[key]) and p["speed_mps"] > 0]
        if not ok:
            continue
        ok.sort(key=lambda p: p["frequency_hz"])  # the line follows the sweep (speed need not rise with it)
        for ax, x in zip(axes, ("speed_mps", "froude")):
            ax.plot([p[x] for p in ok], [p[key] for p in ok], "o-", label=name, ms=4)
    axes[1].axvline(BIOLOGICAL_WALK_TROT_FROUDE, color="k", ls="--", lw=1)
    axes[1].text(BIOLOGICAL_WALK_TROT_FROUDE, axes[1].get_ylim()[1] * 0.95, " horse walk-trot (Fr 0.35)",
                 fontsize=8, va="top")
    for c in data["crossings"]:
        if set(c["modes"]) == {"walk", "trot"}:
            axes[0].axvline(c["speed_mps"], color="gray", ls=":", lw=1)
            axes[1].axvline(c["froude"], color="gray", ls=":", lw=1)
    axes[0].set_xlabel("mean forward speed (m/s)")
    axes[1].set_xlabel("Froude number v^2 / (g l)")
    axes[1].set_xscale("log")
    from matplotlib.ticker import FuncFormatter

    for ax in axes:
        # a log axis: a mode that barely moves reaches CoT 50 and would flatten every other curve
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)
        ax.set_ylabel(f"cost of transport ({'absolute work' if key == 'cot' else key}, log)")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, ncol=2)
    fig.suptitle(f"CoT against speed, gait frequency {data['frequencies_hz'][0]:g}-{data['frequencies_hz'][-1]:g} Hz "
                 "(points in frequency order; dotted: walk-trot crossings)")
    fig.tight_layout()
    save_figure(fig, path)


__all__ = ["speed_range", "walk_trot_crossing", "plot", "FREQUENCIES_HZ"]
