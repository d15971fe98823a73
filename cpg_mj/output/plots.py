"""Figures: CPG signals (Fig. 4, Fig. 6), gait phase diagrams (Fig. 5, Table 3).

Matplotlib with the Agg backend, so nothing needs a display. Every function writes one
PNG atomically and returns its path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cpg_mj.network.modes import LEGS
from cpg_mj.util import io


class _Pyplot:
    """``matplotlib.pyplot`` with the Agg backend, imported on first use: matplotlib is
    most of the time a command would otherwise take to start, and most commands and every
    worker of a cluster start without drawing anything."""

    _module = None

    def __getattr__(self, name):
        if _Pyplot._module is None:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot

            _Pyplot._module = matplotlib.pyplot
        return getattr(_Pyplot._module, name)


plt = _Pyplot()

LEG_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e")


def save_figure(fig, path) -> Path:
    with io.atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def signals_figure(rec: dict, params, path, schedule=None, title="", show_b=False) -> Path:
    """x_i against steps (and b_i below it with the dead-zone line if ``show_b``)."""
    n = rec["x"].shape[1]
    rows = 2 if show_b else 1
    fig, axes = plt.subplots(rows, 1, figsize=(11, 3.2 * rows + 0.6), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for i in range(n):
        lbl = f"x{i + 1} ({LEGS[i]})" if i < len(LEGS) else f"x{i + 1}"
        ax.plot(rec["t"], rec["x"][:, i], lw=1.0, color=LEG_COLORS[i % 4] if n <= 4 else None, label=lbl)
    ax.set_ylabel("x_i")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    ax.set_title(title or "CPG outputs")
    ax.grid(alpha=0.3)
    if show_b:
        axb = axes[1, 0]
        for i in range(n):
            axb.plot(rec["t"], rec["b"][:, i], lw=1.0, color=LEG_COLORS[i % 4] if n <= 4 else None, label=f"b{i + 1}")
        axb.axhline(params.dead_zone_width, color="k", ls="--", lw=0.8, label=f"b = {params.dead_zone_width}")
        axb.set_ylabel("b_i")
        axb.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
        axb.grid(alpha=0.3)
    if schedule is not None:
        for s, m in schedule.entries:
            for a in axes[:, 0]:
                a.axvline(s, color="0.3", lw=0.8)
            ax.annotate(m.name, (s, 1.0), xycoords=("data", "axes fraction"), xytext=(4, -12),
                        textcoords="offset points", fontsize=9, weight="bold")
    axes[-1, 0].set_xlabel(f"step (dt = {params.dt})")
    fig.tight_layout()
    return save_figure(fig, path)


def gait_phase_figure(modes, path) -> Path:
    """Intended leg phases per mode, drawn on the body layout (as the paper's Fig. 3, 5).

    Each panel is one mode seen from above, head up: LF top left, RF top right, LH bottom
    left, RH bottom right; each leg shows its lag behind LF in cycles, coloured by lag.
    """
    pos = {"LF": (0, 1), "RF": (1, 1), "LH": (0, 0), "RH": (1, 0)}
    cmap = plt.get_cmap("twilight")
    cols = 4
    rows = int(np.ceil(len(modes) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, m in zip(axes.flat, modes):
        ax.add_patch(plt.Rectangle((0.2, -0.15), 0.6, 1.3, color="0.9", zorder=0))
        ax.annotate("", (0.5, 1.35), (0.5, 1.1), arrowprops=dict(arrowstyle="->", color="0.4"))
        for i, lag in enumerate(m.intended_lags[:4]):
            x, y = pos[LEGS[i]]
            txt = "-" if not np.isfinite(lag) else f"{lag:g}"
            color = cmap(lag) if np.isfinite(lag) else "0.7"
            ax.scatter([x], [y], s=900, color=color, edgecolor="k", zorder=2)
            ax.text(x, y, txt, ha="center", va="center", fontsize=9, zorder=3,
                    color="w" if np.isfinite(lag) and 0.2 < lag < 0.8 else "k")
            ax.text(x, y - 0.32, LEGS[i], ha="center", va="center", fontsize=8, color="0.3")
        ax.set_xlim(-0.45, 1.45)
        ax.set_ylim(-0.6, 1.5)
        ax.set_title(m.name, fontsize=11)
    fig.suptitle("Intended lag of each leg behind LF (cycles); head up")
    fig.tight_layout()
    return save_figure(fig, path)


def mode_signals_figure(rec: dict, mode_name: str, path, seconds: float = 3.0) -> Path:
    """CPG outputs and measured hip angles of one physics run over its last ``seconds``."""
    t = rec["t"]
    sel = t >= t[-1] - seconds
    fig, axes = plt.subplots(2, 1, figsize=(9, 4.6), sharex=True)
    for i in range(4):
        axes[0].plot(t[sel], rec["cpg_x"][sel, i], color=LEG_COLORS[i], lw=1.2, label=LEGS[i])
        axes[1].plot(t[sel], np.degrees(rec["hip_angle"][sel, i]), color=LEG_COLORS[i], lw=1.2)
    axes[0].set_ylabel("CPG x_i")
    axes[1].set_ylabel("hip angle (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    axes[0].set_title(f"{mode_name}: network output and hip angle in physics")
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def gait_diagram(intervals: dict, mode_name: str, path, t0: float, t1: float, intended=None) -> Path:
    """Footfall diagram: a bar per leg wherever its foot touches the ground."""
    fig, ax = plt.subplots(figsize=(9, 2.4))
    for row, leg in enumerate(LEGS):
        spans = [(a, b - a) for a, b in intervals.get(leg, []) if b > t0 and a < t1]
        ax.broken_barh(spans, (row - 0.38, 0.76), color=LEG_COLORS[row])
    ax.set_yticks(range(4), LEGS)
    ax.set_ylim(3.6, -0.6)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("time (s)   (bars: foot on the ground)")
    title = f"{mode_name}: gait diagram"
    if intended is not None:
        title += "   intended lags " + " ".join(f"{LEGS[i]} {x:g}" for i, x in enumerate(intended))
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def score_chart(rows: list[dict], terms: tuple[str, ...], path, selected: str, pareto, tie=()) -> Path:
    """Stacked weighted score terms per mode (bars sum to the total), best first."""
    names = [r["name"] for r in rows]
    fig, ax = plt.subplots(figsize=(10, 0.5 * len(rows) + 1.6))
    left = np.zeros(len(rows))
    colors = ("#4c72b0", "#55a868", "#c44e52", "#8172b2", "#ccb974")
    wsum = sum(rows[0]["weights"][k] for k in terms) if rows else 1.0
    for j, k in enumerate(terms):
        vals = np.array([0.0 if not r["upright"] else r["weights"][k] * r[k] / wsum for r in rows])
        ax.barh(range(len(rows)), vals, left=left, color=colors[j % len(colors)],
                label=f"{k} (w = {rows[0]['weights'][k]:g})")
        left += vals
    for i, r in enumerate(rows):
        tag = (" best (tie)" if len(tie) > 1 and r["name"] in tie else " selected") if r["name"] == selected else (
            " tied" if len(tie) > 1 and r["name"] in tie else "")
        tag += " pareto" if r["name"] in pareto else ""
        tag += "" if r["upright"] else " FELL"
        ax.errorbar([r["score"]], [i], xerr=[[r["score_std"]], [r["score_std"]]], color="k", capsize=3, lw=1)
        ax.text(max(left[i], r["score"]) + 0.01, i, f"{r['score']:.3f}{tag}", va="center", fontsize=9)
    ax.set_yticks(range(len(rows)), names)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.05)
    ax.set_xlabel("score (weighted terms; bar = mean total, whisker = spread over seeds)")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Mode scores")
    fig.tight_layout()
    return save_figure(fig, path)


def footfall_grid(intervals: dict, path, t0: float, t1: float, title: str = "") -> Path:
    """Footfall diagrams of several runs, one panel per run (``intervals[label]`` as in
    :func:`gait_diagram`), sharing the time axis of ``[t0, t1]``."""
    n = max(1, len(intervals))
    fig, axes = plt.subplots(n, 1, figsize=(9, 0.95 * n + 0.9), sharex=True, squeeze=False)
    for ax, (label, iv) in zip(axes[:, 0], intervals.items()):
        for row, leg in enumerate(LEGS):
            spans = [(a, b - a) for a, b in iv.get(leg, []) if b > t0 and a < t1]
            ax.broken_barh(spans, (row - 0.38, 0.76), color=LEG_COLORS[row])
        ax.set_yticks(range(4), LEGS, fontsize=6)
        ax.set_ylim(3.6, -0.6)
        ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlim(t0, t1)
    axes[-1, 0].set_xlabel("time (s)   (bars: foot on the ground)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
