"""Measure the dead-zone readings of b_i and the locking range over A and k.

Prints the two tables of docs/network-and-dead-zone.md; with ``--out DIR`` it also writes
``dead_zone.json`` and a ``manifest.json`` there, a run folder that
``python experiments/make_docs.py --store DIR dead-zone`` stores for the docs:

    python experiments/dead_zone.py
    python experiments/dead_zone.py --out results/dead-zone
"""

import argparse
import datetime
import sys
from pathlib import Path

import numpy as np

import cpg_mj
from cpg_mj.output.provenance import git_commit, versions
from cpg_mj.util import io

GRID_A = (0.25, 0.5, 0.75, 1.0)
GRID_K = (0.5, 1.0, 2.0)
GRID_STEPS = 6000
GRID_WINDOW = 1000


def measure(random_starts: int) -> dict:
    """Every dead-zone reading on the 8 modes, and the upper reading over A x k."""
    study = cpg_mj.dead_zone_study(random_starts=random_starts)
    readings = {reading: {k: r[k] for k in ("modes_locked", "max_error_cycles", "max_amplitude_dev",
                                            "random_worst_error_cycles", "random_locked_fraction",
                                            "dead_band_cycles")}
                for reading, r in study.items()}
    grid = []
    for A in GRID_A:
        for k in GRID_K:
            res = cpg_mj.steady_state(cpg_mj.CPGParams(A=A, k=k), steps=GRID_STEPS, window=GRID_WINDOW)
            grid.append({"A": A, "k": k, "modes_locked": sum(x.locked for x in res),
                         "max_error_cycles": max(float(np.max(x.errors)) for x in res)})
    return {"random_starts": random_starts, "steps": 4000, "window": 1000, "readings": readings,
            "grid": {"steps": GRID_STEPS, "window": GRID_WINDOW, "A": list(GRID_A), "k": list(GRID_K),
                     "points": grid}}


def tables(data: dict) -> str:
    n = data["random_starts"]
    lines = ["| reading | modes locked (paper start) | max error (cycles) | max amplitude deviation "
             f"| locked from {n} random starts per mode | worst error, random starts |", "|---|---|---|---|---|---|"]
    for reading, r in data["readings"].items():
        lines.append(f"| `{reading}` | {r['modes_locked']}/8 | {r['max_error_cycles']:.3f} | "
                     f"{100 * r['max_amplitude_dev']:.1f}% | {100 * r['random_locked_fraction']:.0f}% | "
                     f"{r['random_worst_error_cycles']:.3f} |")
    g = data["grid"]
    cell = {(p["A"], p["k"]): p for p in g["points"]}
    lines += ["", "| A \\ k | " + " | ".join(f"{k:g}" for k in g["k"]) + " |", "|---" * (len(g["k"]) + 1) + "|"]
    for A in g["A"]:
        lines.append(f"| {A:g} | " + " | ".join(
            f"{cell[A, k]['modes_locked']}/8 ({cell[A, k]['max_error_cycles']:.3f})" for k in g["k"]) + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--random-starts", type=int, default=32)
    p.add_argument("--out", type=Path, default=None, help="also write dead_zone.json and manifest.json here")
    args = p.parse_args(argv)
    data = measure(args.random_starts)
    print(tables(data))
    if args.out is not None:
        out = io.ensure_dir(args.out)
        io.write_json(out / "dead_zone.json", data)
        io.write_json(out / "manifest.json", {
            "tool": "cpg-mj experiments/dead_zone.py", "status": "complete",
            "created": datetime.datetime.now().isoformat(timespec="seconds"),
            "command": ["python", "experiments/dead_zone.py"] + (argv if argv is not None else sys.argv[1:]),
            "versions": versions(), "git_commit": git_commit(), "files": ["dead_zone.json"]})
        print(f"wrote {out}/dead_zone.json, manifest.json")


if __name__ == "__main__":
    main()
