"""Do the numbers depend on the solver? Trot's cost of transport, speed and foot slip at the
default physics and with each of: the timestep halved, the solver iterations doubled,
elliptic cones... (condim 6: rolling and torsional friction), printed side by side with the
relative change of each against the default.

A measurement is trustworthy when halving the timestep changes CoT by less than 5%: a
larger change means the default timestep does not resolve the contacts.

    python experiments/convergence.py                       # our quadruped, trot, 10 s, 3 seeds
    python experiments/convergence.py --robot go1 --mode walk --seconds 20 --json out.json
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import sys

import numpy as np

import cpg_mj
from cpg_mj.metrics.slip import foot_slip_speeds, slip_ratio
from cpg_mj.robots.registry import get_robot

DEFAULT_SETTLE_S = 2.0


def variants(model):
    """(name, edit) pairs: each edit changes a copy of the compiled model in place."""
    def halve_dt(m):
        m.opt.timestep = m.opt.timestep / 2

    def double_iterations(m):
        m.opt.iterations = 2 * m.opt.iterations
        m.opt.ls_iterations = 2 * m.opt.ls_iterations

    def condim6(m):
        m.geom_condim[:] = 6

    return [("default", None), ("timestep / 2", halve_dt), ("solver iterations x 2", double_iterations),
            ("condim 6", condim6)]


def measure(robot, mode: str, seconds: float, seeds: int) -> dict:
    res = cpg_mj.evaluate(robot, modes=[mode], seconds=seconds, seeds=seeds)
    model = robot.load_model()
    row = res.table[0]
    slips = []
    for s in range(seeds):
        rec = res.recordings[mode][s]
        t = np.asarray(rec["t"])
        w = t >= DEFAULT_SETTLE_S
        dt = float(t[1] - t[0])
        sp = foot_slip_speeds(model, robot, np.asarray(rec["qpos"])[w], np.asarray(rec["foot_contact"])[w], dt)
        slips.append(slip_ratio(sp, np.asarray(rec["torso_pos"])[w], dt))
    return {"cot": float(row["cost_of_transport"]), "speed_mps": float(row["forward_speed_mps"]),
            "slip_ratio": float(np.mean(slips)), "upright": f"{row['n_upright']}/{seeds}",
            "timestep_s": float(model.opt.timestep), "iterations": int(model.opt.iterations),
            "condim": int(np.max(model.geom_condim))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="quadruped")
    p.add_argument("--mode", default="trot")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--json", help="also write the table as JSON to this file")
    a = p.parse_args(argv)
    base = get_robot(a.robot)
    rows = []
    for name, edit in variants(base.load_model()):
        robot = base
        if edit is not None:
            m = copy.deepcopy(base.load_model())
            edit(m)
            robot = dataclasses.replace(base, compiled=m)
        rows.append({"variant": name, **measure(robot, a.mode, a.seconds, a.seeds)})
    ref = rows[0]
    print(f"{a.robot}, {a.mode}, {a.seconds:g} s x {a.seeds} seeds (window after {DEFAULT_SETTLE_S:g} s)")
    print(f"{'variant':24s} {'dt (ms)':>8s} {'iter':>5s} {'condim':>6s} {'CoT':>7s} {'dCoT':>7s} "
          f"{'speed':>7s} {'dspeed':>7s} {'slip':>6s} {'upright':>7s}")
    for r in rows:
        dc = (r["cot"] / ref["cot"] - 1) * 100 if math.isfinite(ref["cot"]) else math.nan
        dv = (r["speed_mps"] / ref["speed_mps"] - 1) * 100 if ref["speed_mps"] else math.nan
        r["cot_change_pct"], r["speed_change_pct"] = dc, dv
        print(f"{r['variant']:24s} {r['timestep_s'] * 1e3:8.2f} {r['iterations']:5d} {r['condim']:6d} "
              f"{r['cot']:7.3f} {dc:+6.1f}% {r['speed_mps']:7.3f} {dv:+6.1f}% {r['slip_ratio']:6.3f} {r['upright']:>7s}")
    halved = rows[1]
    ok = abs(halved["cot_change_pct"]) < 5.0
    print(f"timestep converged (|dCoT| < 5% at half the timestep): {'yes' if ok else 'NO'}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"robot": a.robot, "mode": a.mode, "seconds": a.seconds, "seeds": a.seeds, "rows": rows,
                       "timestep_converged": ok}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
