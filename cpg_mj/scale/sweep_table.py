"""The sweep's table and summary: one row per (point, mode), which mode wins where.

Columns: the swept parameters (by name), ``point`` (the hash), ``mode``, ``rank``,
``winner``, then every field of :func:`cpg_mj.selection.evaluation.mode_row` with its ``spread``
dict flattened to ``spread.<field>``. CSV and JSON lines follow :mod:`cpg_mj.util.io`'s one
convention (``inf`` / ``"inf"``).
"""

from __future__ import annotations

import csv
import io as _io
import json
import textwrap
from pathlib import Path

import numpy as np

from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.output.plots import plt, save_figure
from cpg_mj.scale.grid import Grid, format_value
from cpg_mj.util import io
from cpg_mj.util.io import csv_value as _csv_value
from cpg_mj.util.io import decode_non_finite, json_safe

TABLE_CSV = "results.csv"
TABLE_JSONL = "results.jsonl"


def _decode(v, key=""):
    """Inverse of json_safe's non-finite strings (names and reasons stay strings)."""
    return decode_non_finite(v)


LEAD_COLUMNS = ("point", "mode", "rank", "winner")


def build_table(grid: Grid, records: dict[str, dict]) -> tuple[list[dict], list[str]]:
    """One row per (point, mode), in grid order and, within a point, evaluate's ranking."""
    rows, columns = [], None
    for p in grid.points:
        rec = records[p.hash]
        for rank, mr in enumerate(rec["rows"], 1):
            mr = _decode(mr)
            row = dict(p.values)
            row.update(point=p.hash, mode=mr["name"], rank=rank, winner=mr["name"] == rec["selected"])
            for k, v in mr.items():
                if k in ("name", "weights"):
                    continue
                if k == "spread":
                    row.update({f"spread.{s}": x for s, x in v.items()})
                else:
                    row[k] = v
            rows.append(row)
            if columns is None:
                columns = list(row)
    return rows, columns or list(grid.swept) + list(LEAD_COLUMNS)


def write_table(out: Path, rows: list[dict], columns: list[str]) -> dict[str, Path]:
    """``results.csv`` and ``results.jsonl`` (atomically)."""
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_csv_value(r.get(c)) for c in columns])
    lines = "".join(json.dumps(json_safe({c: r.get(c) for c in columns}), allow_nan=False) + "\n" for r in rows)
    return {TABLE_CSV: io.write_text(out / TABLE_CSV, buf.getvalue()),
            TABLE_JSONL: io.write_text(out / TABLE_JSONL, lines)}


# ------------------------------------------------------------------------- summary
def _mode_order(rows) -> list[str]:
    names = [m.name for m in PAPER_MODES]
    extra = [m for m in dict.fromkeys(r["mode"] for r in rows) if m not in names]
    return names + extra


def _winners(grid: Grid, rows: list[dict]) -> dict[str, dict]:
    """Per point hash: its winning row."""
    return {r["point"]: r for r in rows if r["winner"]}


def _majority(hashes: list[str], win: dict[str, dict], score: dict[tuple[str, str], float], order):
    """The most frequent winner over some points; ties by mean score there, then mode order."""
    counts: dict[str, int] = {}
    for h in hashes:
        counts[win[h]["mode"]] = counts.get(win[h]["mode"], 0) + 1
    if not counts:  # every point here failed
        return None, 0, counts

    def key(m):
        s = [score[(h, m)] for h in hashes if (h, m) in score]
        return (-counts[m], -(sum(s) / len(s)) if s else 0.0, order.index(m))

    best = min(counts, key=key)
    return best, counts[best], counts


def summarize(grid: Grid, rows: list[dict]) -> tuple[dict, str]:
    """Which mode wins where: counts, per-mode regions, a table over the first two swept
    parameters (majority over the others) and per-parameter majorities."""
    order = _mode_order(rows)
    win = _winners(grid, rows)
    score = {(r["point"], r["mode"]): r["score"] for r in rows}
    keys = list(grid.swept)
    n = len(grid.points)
    counts = {m: sum(w["mode"] == m for w in win.values()) for m in order}
    counts = {m: c for m, c in sorted(counts.items(), key=lambda kv: (-kv[1], order.index(kv[0]))) if c}
    fixed = grid.points[0].config
    lines = [f"sweep of {n} points ({' x '.join(f'{k} ({len(v)})' for k, v in grid.swept.items())}); "
             f"robot {fixed.sim.robot_name}" + (f", {fixed.sim.seconds:g} s, {fixed.seeds} seed(s)"
                                          if "seconds" not in keys and "seeds" not in keys else ""),
             "winners: " + ", ".join(f"{m} {c}/{n}" for m, c in counts.items())]
    fell = [h for h, w in win.items() if not w["upright"]]
    if fell:
        lines.append(f"at {len(fell)} of {n} points no mode stayed upright in every seed")
    regions = {}
    lines.append("where each mode wins:")
    for m in counts:
        hs = [p for p in grid.points if win[p.hash]["mode"] == m]
        reg = {k: [v for v in grid.swept[k] if any(p.values[k] == v for p in hs)] for k in keys}
        regions[m] = reg
        desc = "; ".join(f"{k} in {{{', '.join(format_value(v) for v in vs)}}}" for k, vs in reg.items())
        best = max(hs, key=lambda p: win[p.hash]["score"])
        lines.append(f"  {m:8s} {len(hs):3d} point(s): {desc}; best score {win[best.hash]['score']:.3f} at "
                     + ", ".join(f"{k} = {format_value(v)}" for k, v in best.values.items()))
    cells = _cells(grid, win, score, order)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    others = keys[2:]
    title = f"winning mode by {x}" + (f" (rows) and {y} (columns)" if y else "")
    if others:
        title += f", majority over {', '.join(others)}"
    lines.append(title + ":")
    yvals = grid.swept[y] if y else [None]
    width = max(8, *(len(format_value(v)) + 1 for v in yvals if v is not None), *(len(m) + 6 for m in order))
    lines.append(" " * 14 + "".join(f"{format_value(v) if v is not None else '':>{width}s}" for v in yvals))
    for xv in grid.swept[x]:
        cellt = []
        for yv in yvals:
            c = cells[(json.dumps(xv), json.dumps(yv))]
            cellt.append("(failed)" if c["mode"] is None else c["mode"] + (f" {c['count']}/{c['n']}" if c["n"] > 1 else ""))
        lines.append(f"  {format_value(xv):>12s}" + "".join(f"{t:>{width}s}" for t in cellt))
    by_param = {}
    if len(keys) > 1:
        lines.append("majority winner per parameter value:")
        for k in keys:
            parts = []
            for v in grid.swept[k]:
                hs = [p.hash for p in grid.points if p.values[k] == v]
                best, c, _ = _majority(hs, win, score, order)
                by_param.setdefault(k, []).append({"value": v, "mode": best, "count": c, "n": len(hs)})
                parts.append(f"{format_value(v)}: {best or '(failed)'} {c}/{len(hs)}")
            lines.append(f"  {k}: " + ", ".join(parts))
    summary = {
        "points": n, "swept": keys, "counts": counts, "regions": regions,
        "winners": [{"point": p.hash, **p.values, "mode": win[p.hash]["mode"], "score": win[p.hash]["score"],
                     "upright": win[p.hash]["upright"]} for p in grid.points],
        "heatmap": {"x": x, "y": y, "aggregated_over": others,
                    "cells": [{x: json.loads(a), **({y: json.loads(b)} if y else {}), **c}
                              for (a, b), c in cells.items()]},
        "by_param": by_param,
    }
    return summary, "\n".join(lines)


def _cells(grid: Grid, win, score, order) -> dict:
    keys = list(grid.swept)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    cells = {}
    for xv in grid.swept[x]:
        for yv in (grid.swept[y] if y else [None]):
            hs = [p.hash for p in grid.points if p.values[x] == xv and (y is None or p.values[y] == yv)]
            best, c, counts = _majority(hs, win, score, order)
            if best is None:  # no finished point in this cell (they failed)
                cells[(json.dumps(xv), json.dumps(yv))] = {"mode": None, "count": 0, "n": 0, "score": None,
                                                           "counts": {}}
                continue
            sc = [score[(h, best)] for h in hs]
            cell = {"mode": best, "count": c, "n": len(hs), "score": sum(sc) / len(sc), "counts": counts}
            if len(hs) == 1:
                others = sorted((s for (h, m), s in score.items() if h == hs[0] and m != best), reverse=True)
                cell["margin"] = cell["score"] - others[0] if others else None
            cells[(json.dumps(xv), json.dumps(yv))] = cell
    return cells


def sweep_heatmap(grid, rows: list[dict], path) -> Path:
    """A heat map of the winning mode over the first two swept parameters (PNG, atomic)."""
    order = _mode_order(rows)
    win = _winners(grid, rows)
    score = {(r["point"], r["mode"]): r["score"] for r in rows}
    cells = _cells(grid, win, score, order)
    keys = list(grid.swept)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    xs = grid.swept[x]
    ys = grid.swept[y] if y else [None]
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    palette = list(plt.get_cmap("tab10").colors)
    colors = [palette[i % len(palette)] for i in range(len(order))]
    if any(c["mode"] is None for c in cells.values()):  # cells whose points all failed: grey
        order = order + [None]
        colors = colors + [(0.8, 0.8, 0.8)]
    idx = np.zeros((len(ys), len(xs)), dtype=int)
    fig, ax = plt.subplots(figsize=(max(6.5, 1.5 * len(xs) + 2.5), max(3.5, 0.9 * len(ys) + 2.4)))
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            idx[j, i] = order.index(cells[(json.dumps(xv), json.dumps(yv))]["mode"])
    ax.imshow(idx, cmap=ListedColormap(colors), vmin=-0.5, vmax=len(order) - 0.5, origin="lower", aspect="auto")
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            c = cells[(json.dumps(xv), json.dumps(yv))]
            if c["mode"] is None:
                ax.text(i, j, "failed", ha="center", va="center", fontsize=9, color="black")
                continue
            if c["n"] > 1:
                sub = f"{c['count']}/{c['n']} points"
            else:
                sub = f"{c['score']:.3f}" + (f" (+{c['margin']:.3f})" if c.get("margin") is not None else "")
            fell = not all(win[h]["upright"] for h in [p.hash for p in grid.points if p.values[x] == xv
                                                       and (y is None or p.values[y] == yv)])
            ax.text(i, j, f"{c['mode']}\n{sub}" + (" (fell)" if fell else ""), ha="center", va="center",
                    fontsize=9, color="black")
    ax.set_xticks(range(len(xs)), [format_value(v) for v in xs])
    ax.set_xlabel(x)
    if y:
        ax.set_yticks(range(len(ys)), [format_value(v) for v in ys])
        ax.set_ylabel(y)
    else:
        ax.set_yticks([])
    others = keys[2:]
    cfg = grid.points[0].config
    title = f"winning mode over {x}" + (f" x {y}" if y else "")
    sub = f"robot {cfg.sim.robot_name}; {len(grid.points)} points; cell text: winner and "
    if others:
        n_other = len(grid.points) // (len(xs) * len(ys))
        title += (f"\nmajority over the other swept parameters ({n_other} points per cell): "
                  f"{', '.join(others)}")
        sub += "points it wins"
    else:
        sub += "its score (+ lead over the runner-up)"
    width = max(70, int(fig.get_figwidth() * 14))
    ax.set_title("\n".join(textwrap.fill(t, width) for t in (title + "\n" + sub).split("\n")), fontsize=10)
    used = [m for m in order if any(c["mode"] == m for c in cells.values())]
    ax.legend(handles=[Patch(color=colors[order.index(m)], label=m or "failed") for m in used], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), fontsize=9, title="mode")
    fig.tight_layout()
    return save_figure(fig, path)
