"""The hip shapes side by side: the symmetric sine and the phase-warped hip whose duty
factor is real (``--shapes`` adds the linear-stance hip), for every mode at one duty
factor (cpg_mj.robots.legs).

Prints, per mode and shape: upright seeds, forward speed, CoT, slip ratio, the most
touchdowns per cycle of any foot (1.0: every foot lands once per cycle), the footfall error
and the measured duty factors; ``--json FILE`` keeps the table (docs/robots.md is
generated from it).

    python experiments/mapping_shapes.py                        # our quadruped, duty 0.75, 10 s x 2 seeds
    python experiments/mapping_shapes.py --duty 0.6 --seconds 20 --seeds 3 --json out.json
    python experiments/mapping_shapes.py --robots quadruped,go1,spot --seconds 10 --seeds 1   # each robot's own mapping
    python experiments/mapping_shapes.py --shapes sine,warped,linear

With ``--robots`` it also compares the shapes on each listed robot at that robot's own
mapping (its description's ``[mapping]``, only the shape changed): modes upright, modes
moving forward, and the medians over the modes of speed, CoT and slip ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys

import cpg_mj
from cpg_mj.robots.legs import SHAPES


def median(values) -> float:
    return float(statistics.median(values))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="quadruped")
    p.add_argument("--duty", type=float, default=0.75)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--robots", default="", help="comma-separated robots to compare at their own mappings")
    p.add_argument("--shapes", default="sine,warped", help="hip shapes to compare, comma-separated")
    p.add_argument("--json", help="also write the table as JSON to this file")
    a = p.parse_args(argv)
    shapes = a.shapes.split(",")
    bad = [x for x in shapes if x not in SHAPES]
    if bad or not shapes:
        print(f"mapping_shapes: --shapes must be among {', '.join(SHAPES)}, got {a.shapes!r}", file=sys.stderr)
        return 2
    robot = cpg_mj.get_robot(a.robot)
    rows = []
    for shape in shapes:
        mapping = dataclasses.replace(robot.mapping, duty_factor=a.duty, shape=shape)
        res = cpg_mj.evaluate(robot, seconds=a.seconds, seeds=a.seeds, mapping=mapping)
        for r in sorted(res.table, key=lambda r: [m.name for m in res.modes].index(r["name"])):
            rows.append({"shape": shape, "mode": r["name"], "upright": f"{r['n_upright']}/{a.seeds}",
                         "speed_mps": r["forward_speed_mps"], "cot": r["cost_of_transport"],
                         "slip_ratio": r["slip_ratio"], "touchdowns_per_cycle_max": max(r["touchdowns_per_cycle"]),
                         "footfall_error_cycles": r["footfall_error_cycles"], "duty_factor": r["duty_factor"]})
    print(f"{a.robot}, duty factor {a.duty:g}, {a.seconds:g} s x {a.seeds} seeds, mapping {robot.mapping}")
    print(f"{'mode':8s} {'shape':7s} {'upright':>7s} {'speed':>6s} {'CoT':>6s} {'slip':>5s} {'td/cyc':>6s} "
          f"{'fferr':>6s}  duty LF RF LH RH")
    for r in rows:
        print(f"{r['mode']:8s} {r['shape']:7s} {r['upright']:>7s} {r['speed_mps']:6.3f} {r['cot']:6.2f} "
              f"{r['slip_ratio']:5.2f} {r['touchdowns_per_cycle_max']:6.2f} {r['footfall_error_cycles']:6.3f}  "
              + " ".join(f"{d:.2f}" for d in r["duty_factor"]))
    robot_rows = []
    for name in [n for n in a.robots.split(",") if n]:
        spec = cpg_mj.get_robot(name)
        for shape in shapes:
            res = cpg_mj.evaluate(spec, seconds=a.seconds, seeds=a.seeds,
                                  mapping=dataclasses.replace(spec.mapping, shape=shape))
            t = res.table
            robot_rows.append({"robot": spec.name, "shape": shape, "upright": sum(r["upright"] for r in t),
                               "forward": sum(r["upright"] and r["forward_speed_mps"] > 0.01 for r in t),
                               "modes": len(t), "median_speed_mps": median([r["forward_speed_mps"] for r in t]),
                               "median_cot": median([r["cost_of_transport"] for r in t]),
                               "median_slip_ratio": median([r["slip_ratio"] for r in t])})
            r = robot_rows[-1]
            print(f"{r['robot']:14s} {shape:7s} upright {r['upright']}/{r['modes']} forward {r['forward']}/{r['modes']} "
                  f"median speed {r['median_speed_mps']:.3f} CoT {r['median_cot']:.2f} slip {r['median_slip_ratio']:.2f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(cpg_mj.util.io.json_safe({"robot": a.robot, "duty_factor": a.duty, "seconds": a.seconds,
                                                "seeds": a.seeds, "rows": rows, "robot_rows": robot_rows}), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
