"""A robot x mode table: all 8 modes on every registered robot, and the acceptance
criteria (:func:`cpg_mj.robots.registry.acceptance`) checked per run.

For each robot, ``run_evaluation`` with ``cpg-mj evaluate``'s defaults (2 Hz, default
weights, the robot's own mapping; no videos), ``--seconds`` and ``--seeds`` as given, so
the numbers are those of ``cpg-mj evaluate --robot NAME --seconds 20 --seeds 3
--no-video``. A cell is forward speed (m/s) / cost of transport / worst hip phase error
over the seeds (cycles); the selected mode is bold. The last columns are
:func:`cpg_mj.robots.registry.acceptance`.

    python experiments/robot_table.py                          # every registered robot
    python experiments/robot_table.py go1 tests/data/aliengo.toml --seconds 20 --seeds 3
"""

from __future__ import annotations

import argparse
import time

import cpg_mj
from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.robots.registry import REGISTRY, acceptance, get_robot


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robots", nargs="*", help="registry names or description files (default: all)")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    names = [m.name for m in PAPER_MODES]
    print("| robot | " + " | ".join(names) + " | upright | forward | worst phase error | criteria |")
    print("|---" * (len(names) + 5) + "|")
    out = {}
    for name in a.robots or list(REGISTRY):
        robot = get_robot(name)
        t0 = time.time()
        res = cpg_mj.evaluate(robot, seeds=a.seeds, seconds=a.seconds)
        acc = acceptance(res)
        rows = {r["name"]: r for r in res.rows}
        cells = []
        for m in names:
            r = rows[m]
            worst = max(res.metrics[(m, s)].phase_error_cycles for s in range(a.seeds))
            cell = f"{r['forward_speed_mps']:+.3f} / {r['cost_of_transport']:.1f} / {worst:.3f}"
            cells.append(f"**{cell}**" if m == res.selection.mode else cell)
        print(f"| {robot.name} | " + " | ".join(cells) + f" | {'all' if acc['all_upright'] else 'NO'} | "
              f"{acc['n_forward']}/8 | {acc['max_phase_error']:.3f} | {'met' if acc['ok'] else 'NOT met'} |",
              flush=True)
        out[robot.name] = {"acceptance": acc, "selected": res.selection.mode, "rows": res.rows,
                           "mapping": vars(robot.mapping), "wall_s": time.time() - t0}
    if a.json:
        from cpg_mj.metrics.measures import json_safe
        from cpg_mj.util import io

        io.write_json(a.json, json_safe(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
