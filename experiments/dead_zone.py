"""Measure the dead-zone readings of b_i and the locking range over A and k.

Prints the tables of the README section "The dead zone":

    python experiments/dead_zone.py
"""

import argparse

import numpy as np

import cpg_mj


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--random-starts", type=int, default=32)
    args = p.parse_args(argv)
    study = cpg_mj.dead_zone_study(random_starts=args.random_starts)
    print("| reading | modes locked (paper start) | max error (cycles) | max amplitude deviation "
          f"| locked from {args.random_starts} random starts per mode | worst error, random starts |")
    print("|---|---|---|---|---|---|")
    for reading, r in study.items():
        print(f"| `{reading}` | {r['modes_locked']}/8 | {r['max_error_cycles']:.3f} | "
              f"{100 * r['max_amplitude_dev']:.1f}% | {100 * r['random_locked_fraction']:.0f}% | "
              f"{r['random_worst_error_cycles']:.3f} |")
    print()
    print("Default reading (upper), locking over A and k (paper start, other values as the paper):")
    print("| A \\ k | 0.5 | 1 | 2 |")
    print("|---|---|---|---|")
    for A in (0.25, 0.5, 0.75, 1.0):
        cells = []
        for k in (0.5, 1.0, 2.0):
            res = cpg_mj.steady_state(cpg_mj.CPGParams(A=A, k=k), steps=6000, window=1000)
            err = max(float(np.max(x.errors)) for x in res)
            cells.append(f"{sum(x.locked for x in res)}/8 ({err:.3f})")
        print(f"| {A} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
