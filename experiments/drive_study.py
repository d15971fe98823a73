"""Measure what the selector needs, the way it drives: each mode's ground and each switch.

Closed loop, each mode's tuned gait (from the robot's drive data) and the drive's speed
loop, on real ground (:mod:`cpg_mj.studies.course_study`). Writes ``drive_study.json``,
``ground.png`` (energy ratio per mode and level, failed levels crossed out) and
``switches.png`` (safe switches and their excess energy) into ``--out``:

    python experiments/drive_study.py --robot quadruped --out DIR
    python experiments/drive_data.py ... --study DIR --out cpg_mj/data/drive/quadruped.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if (ROOT / "cpg_mj").is_dir() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from cpg_mj.output.runfolder import finish_run, writing_run  # noqa: E402
from cpg_mj.studies import course_study as cs  # noqa: E402
from cpg_mj.studies import drive as dr  # noqa: E402
from cpg_mj.studies.terrain import GROUNDS  # noqa: E402
from cpg_mj.util import io  # noqa: E402
from cpg_mj.util.errors import CpgMjError  # noqa: E402


def ground_plot(docs: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(docs)
    doc0 = docs[0]
    cols0 = [(k, q) for k, qs in doc0["levels"].items() for q in qs]
    fig, axes = plt.subplots(n, 1, figsize=(max(6.5, 1.0 + 0.55 * len(cols0)), n * (1.2 + 0.45 * len(doc0["modes"]))),
                             squeeze=False)
    for ax, doc in zip(axes[:, 0], docs):
        _ground_axes(fig, ax, doc)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ground_axes(fig, ax, doc: dict) -> None:
    modes = list(doc["modes"])
    cols = [(k, q) for k, qs in doc["levels"].items() for q in qs]
    r = np.full((len(modes), len(cols)), np.nan)
    failed = np.zeros_like(r, dtype=bool)
    for i, m in enumerate(modes):
        for j, (k, q) in enumerate(cols):
            row = next(x for x in doc["modes"][m][k] if x[0] == q)
            failed[i, j] = not row[1]
            r[i, j] = row[2] if row[1] else np.nan
    im = ax.imshow(r, cmap="viridis_r", aspect="auto", vmin=np.nanmin(r) if np.isfinite(r).any() else 0.5,
                   vmax=np.nanmax(r) if np.isfinite(r).any() else 2.0)
    for i in range(len(modes)):
        for j in range(len(cols)):
            txt = "fell/stuck" if failed[i, j] else f"{r[i, j]:.2f}"
            ax.text(j, i, "X" if failed[i, j] else txt, ha="center", va="center", fontsize=7,
                    color="red" if failed[i, j] else "white")
    names = {"slope_up": "up", "slope_down": "down", "friction": "mu", "rough": "rough"}
    ax.set_xticks(range(len(cols)), [f"{names[k]} {q:g}{'°' if 'slope' in k else ''}" for k, q in cols],
                  rotation=60, fontsize=8)
    ax.set_yticks(range(len(modes)), modes)
    ax.set_title(f"energy per metre on the feature / on flat ground at {doc['speed_mps']:g} m/s "
                 f"(X: a seed fell or did not cross)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03)


def switch_plot(doc: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = list(dict.fromkeys([p["from"] for p in doc["pairs"]] + [p["to"] for p in doc["pairs"]]))
    e = np.full((len(modes), len(modes)), np.nan)
    safe = np.zeros_like(e, dtype=bool)
    for p in doc["pairs"]:
        i, j = modes.index(p["from"]), modes.index(p["to"])
        e[i, j], safe[i, j] = p["excess_j"], p["safe"]
    fig, ax = plt.subplots(figsize=(1.5 + 0.7 * len(modes), 1.2 + 0.6 * len(modes)))
    shown = np.where(safe, e, np.nan)
    im = ax.imshow(shown, cmap="magma_r", aspect="auto")
    mid = np.nanmean(shown) if np.isfinite(shown).any() else 0.0
    for i in range(len(modes)):
        for j in range(len(modes)):
            if i != j and np.isfinite(e[i, j]):
                color = ("white" if e[i, j] > mid else "black") if safe[i, j] else "red"
                ax.text(j, i, f"{e[i, j]:.0f}" if safe[i, j] else "unsafe", ha="center", va="center", fontsize=7,
                        color=color)
    ax.set_xticks(range(len(modes)), modes, rotation=45)
    ax.set_yticks(range(len(modes)), modes)
    ax.set_xlabel("to")
    ax.set_ylabel("from")
    speeds = ", ".join(f"{s['speed_mps']:g}" for s in doc["speeds"])
    ax.set_title(f"switch excess energy (J), safe at every speed of {speeds} m/s both reach", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _speeds(text: str) -> tuple[float, ...]:
    """``--ground-speeds``: increasing positive speeds."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CpgMjError(f"--ground-speeds must be numbers separated by commas, got {text!r}") from None
    if not v or any(not 0 < x <= 3 for x in v) or any(b <= a for a, b in zip(v, v[1:])):
        raise CpgMjError(f"--ground-speeds must increase, each in (0, 3] m/s, got {text!r}")
    return v


def _levels(items) -> dict | None:
    """``--levels KIND=L1,L2,...`` (repeatable): the levels of each kind measured; the
    kinds not given are not measured. None (no ``--levels``): every level of
    :data:`~cpg_mj.studies.course_study.GROUND_LEVELS`."""
    if not items:
        return None
    out = {}
    for item in items:
        kind, _, text = item.partition("=")
        if kind not in cs.GROUND_LEVELS:
            raise CpgMjError(f"--levels: the kind must be one of {', '.join(cs.GROUND_LEVELS)}, got {kind!r}")
        try:
            qs = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise CpgMjError(f"--levels {kind}: levels must be numbers separated by commas, got {text!r}") from None
        lo, hi = cs.LEVEL_RANGES[kind]
        if any(not lo <= q <= hi for q in qs) or any(b == a for a, b in zip(qs, qs[1:])):
            raise CpgMjError(f"--levels {kind}: each level must be in [{lo:g}, {hi:g}] and different, got {text!r}")
        out[kind] = qs
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="quadruped")
    ap.add_argument("--modes", default="walk,trot,bound,mode1,mode2,mode3",
                    help="modes to measure (default: those eligible at some speed on our robot)")
    ap.add_argument("--data", default=None, help="drive data with the curves and gaits (default: the shipped one)")
    ap.add_argument("--only", choices=("ground", "switches"), default=None)
    ap.add_argument("--ground-speeds", default=",".join(f"{v:g}" for v in cs.GROUND_SPEEDS),
                    help="speeds (m/s) of the ground study, comma-separated (default: %(default)s)")
    ap.add_argument("--levels", action="append", default=None, metavar="KIND=L1,L2",
                    help="measure only these levels of KIND (slope_up, slope_down, friction, rough); repeatable")
    ap.add_argument("--ground-build", choices=GROUNDS, default="boxes",
                    help="how the courses' ground is built (default: %(default)s; see cpg-mj drive --help)")
    ap.add_argument("--blend", type=float, default=None,
                    help="gait cycles each switch blends over (default: the drive's, cpg-mj drive --help)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    try:
        a.ground_speeds, a.levels = _speeds(a.ground_speeds), _levels(a.levels)
        settings = {"robot": a.robot, "drive.modes": a.modes.split(","), "drive.ground_build": a.ground_build}
        if a.data:
            settings["drive.data"] = a.data
        if a.blend is not None:
            settings["drive.blend_cycles"] = a.blend
        dc = dr.drive_config(settings)
        data = dr.drive_data(dc)
        modes = [m.name for m in dc.modes]
        missing = [m for m in modes if m not in data.curves]
        if missing:
            raise CpgMjError(f"drive data {data.robot} has no curve for mode {missing[0]}")
    except CpgMjError as e:
        print(f"drive_study: {e}", file=sys.stderr)
        return 2
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    planned = ["drive_study.json"] + (["ground.png"] if a.only != "switches" else []) + (
        ["switches.png"] if a.only != "ground" else [])
    try:
        return _run(a, argv, dc, data, modes, planned, say)
    except CpgMjError as e:
        print(f"drive_study: {e}", file=sys.stderr)
        return 2


def _run(a, argv, dc, data, modes, planned, say) -> int:
    with writing_run(a.out, "drive-study", planned) as out:
        t0 = time.time()
        doc = {"robot": data.robot, "modes": modes, "command": "python experiments/drive_study.py "
               + " ".join(sys.argv[1:] if argv is None else argv), "ground_build": dc.ground_build}
        if a.only != "switches":
            doc["ground"] = [cs.ground_study(dc, data, modes, levels=a.levels, speed=v, say=lambda m, v=v: say(f"{m} at {v:g} m/s"))
                             for v in a.ground_speeds]
        doc["ground_s"] = round(time.time() - t0, 1)
        if a.only != "ground":
            doc["switches"] = cs.switch_study(dc, data, modes, say=say)
        doc["wall_s"] = round(time.time() - t0, 1)
        io.write_json(out / "drive_study.json", io.json_safe(doc))
        if "ground" in doc:
            ground_plot(doc["ground"], out / "ground.png")
        if "switches" in doc:
            switch_plot(doc["switches"], out / "switches.png")
        finish_run(out, "drive-study", planned)
    print(f"wrote {a.out}/ in {doc['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
