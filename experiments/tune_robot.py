"""Check a robot's leg mapping with the real network: is every mode upright and moving?

For each candidate mapping (hip amplitude x knee lift x duty factor) this runs the public
API's evaluation (``cpg_mj.evaluate``: the CPG network, all 8 modes x seeds in one batch,
the same metrics as ``cpg-mj evaluate``) and prints, per candidate: modes upright in every
seed, modes moving forward, the slowest mode's speed, the worst hip phase error and the
mean score. The robot's default mapping is the first row. A candidate "holds" when all
modes stay upright, at least 6 of 8 move forward and every phase error is below 0.1 cycles.

    python experiments/tune_robot.py                         # our quadruped, its default + a small grid
    python experiments/tune_robot.py --robot dmc-quadruped --seconds 10 --seeds 2
    python experiments/tune_robot.py --hip 0.25 --knee 0.3 0.4 0.5 --duty 0.7
"""

from __future__ import annotations

import argparse
import itertools

import cpg_mj

PHASE_LIMIT = 0.1  # cycles: a mode whose legs are further off is not the mode it claims
MIN_FORWARD = 6  # of 8 modes


def check(robot: str, mapping: cpg_mj.LegMapping, seconds: float, seeds: int) -> dict:
    """One candidate: the evaluation's per-mode rows reduced to what decides a mapping."""
    r = cpg_mj.evaluate(robot, seeds=seeds, seconds=seconds, mapping=mapping)
    rows = r.table
    upright = sum(row["upright"] for row in rows)
    forward = sum(row["upright"] and row["forward_speed_mps"] > 0.01 for row in rows)
    worst = max(row["phase_error_cycles"] for row in rows)
    holds = upright == len(rows) and forward >= min(MIN_FORWARD, len(rows)) and worst < PHASE_LIMIT
    return {"upright": upright, "forward": forward, "n": len(rows),
            "slowest": min(row["forward_speed_mps"] for row in rows), "worst_phase": worst,
            "mean_score": sum(row["score"] for row in rows) / len(rows), "selected": r.selected, "holds": holds}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="quadruped")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--hip", type=float, nargs="*", default=[0.2, 0.3])
    p.add_argument("--knee", type=float, nargs="*", default=[0.3, 0.5])
    p.add_argument("--duty", type=float, nargs="*", default=[0.7])
    args = p.parse_args(argv)
    default = cpg_mj.get_robot(args.robot).mapping
    grid = [default] + [cpg_mj.LegMapping(h, k, d) for h, k, d in itertools.product(args.hip, args.knee, args.duty)
                        if (h, k, d) != (default.hip_amplitude, default.knee_lift, default.duty_factor)]
    print(f"robot {args.robot}, {args.seconds:g} s, {args.seeds} seed(s), all modes of the paper")
    print("| hip rad | knee rad | duty | upright | forward | slowest m/s | worst phase err | mean score | selected | holds |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for i, m in enumerate(grid):
        c = check(args.robot, m, args.seconds, args.seeds)
        tag = " (default)" if i == 0 else ""
        print(f"| {m.hip_amplitude:g}{tag} | {m.knee_lift:g} | {m.duty_factor:g} | {c['upright']}/{c['n']} | "
              f"{c['forward']}/{c['n']} | {c['slowest']:+.3f} | {c['worst_phase']:.3f} | {c['mean_score']:.3f} | "
              f"{c['selected']} | {'yes' if c['holds'] else 'no'} |", flush=True)


if __name__ == "__main__":
    main()
