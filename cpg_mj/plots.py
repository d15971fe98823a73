"""Figures: CPG signals (Fig. 4, Fig. 6), gait phase diagrams (Fig. 5, Table 3).

Matplotlib with the Agg backend, so nothing needs a display. Every function writes one
PNG atomically and returns its path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import io  # noqa: E402
from .modes import LEGS  # noqa: E402

LEG_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e")


def _save(fig, path) -> Path:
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
    return _save(fig, path)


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
    return _save(fig, path)
