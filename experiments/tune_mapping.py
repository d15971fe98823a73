"""Find a robot's default leg mapping: the same small experiment for every robot.

For each (hip_amplitude, knee_lift, duty_factor) of a grid (duty factor 0.7 unless
``--duty`` lists others), at 2 Hz, run all 8 modes of the paper through
:func:`cpg_mj.evaluate` (the public API; the scores are ``cpg-mj
evaluate``'s) and check the acceptance criteria of :func:`cpg_mj.robots.registry.acceptance`:
every run upright with no MuJoCo warning, at least 6 of 8 modes advancing in every seed,
every hip phase error <= 0.1 cycles. The chosen mapping is the one that meets them with
the most modes moving forward, then the smallest worst phase error, then the best
selected score. Paste it into the description's ``[mapping]``, then check it with
``cpg-mj evaluate --robot NAME --seconds 20 --seeds 3 --no-video``.

    python experiments/tune_mapping.py go1                 # a registry name
    python experiments/tune_mapping.py path/to/robot.toml --seconds 12 --seeds 2
    python experiments/tune_mapping.py dmc-quadruped --hip 0.4 0.5 --knee 1.0 --duty 0.6 0.7
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import cpg_mj
from cpg_mj.robots.registry import acceptance, get_robot

HIP_AMPLITUDES = (0.2, 0.25, 0.3)
KNEE_LIFTS = (0.4, 0.55, 0.7, 0.85)
DUTY_FACTORS = (0.7,)


def trial(robot, hip: float, knee: float, duty: float, seconds: float, seeds: int) -> dict:
    """The acceptance criteria and the selected mode for one mapping (all 8 modes, one batch)."""
    mapping = dataclasses.replace(robot.mapping, hip_amplitude=hip, knee_lift=knee, duty_factor=duty)
    res = cpg_mj.evaluate(robot, seeds=seeds, seconds=seconds, mapping=mapping)
    return {"hip": hip, "knee": knee, "duty": duty, **acceptance(res),
            "selected": res.selection.mode, "score": res.rows[0]["score"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robot", help="registry name or description file")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--hip", type=float, nargs="+", default=HIP_AMPLITUDES, help="hip amplitudes (rad)")
    p.add_argument("--knee", type=float, nargs="+", default=KNEE_LIFTS, help="knee lifts (rad)")
    p.add_argument("--duty", type=float, nargs="+", default=DUTY_FACTORS, help="duty factors")
    a = p.parse_args(argv)
    robot = get_robot(a.robot)
    grid = list(itertools.product(a.hip, a.knee, a.duty))
    print(f"{robot.name}: {len(grid)} mappings x 8 modes x {a.seeds} seed(s), {a.seconds:g} s, 2 Hz")
    print("| hip_amplitude | knee_lift | duty_factor | upright | modes forward | worst phase error "
          "| selected | score |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    t0 = time.time()
    for hip, knee, duty in grid:
        r = trial(robot, hip, knee, duty, a.seconds, a.seeds)
        rows.append(r)
        print(f"| {hip:g} | {knee:g} | {duty:g} | {'yes' if r['all_upright'] else 'NO'} | "
              f"{r['n_forward']}/8 | {r['max_phase_error']:.3f} | {r['selected']} | {r['score']:.3f} |",
              flush=True)
    best = max(rows, key=lambda r: (r["ok"], r["all_upright"], r["n_forward"], -r["max_phase_error"],
                                    r["score"]))
    verdict = "meets" if best["ok"] else "does NOT meet"
    print(f"\n{time.time() - t0:.0f} s. Chosen ({verdict} the criteria):")
    print(f"[mapping]\nhip_amplitude = {best['hip']:g}\nknee_lift = {best['knee']:g}\n"
          f"duty_factor = {best['duty']:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
