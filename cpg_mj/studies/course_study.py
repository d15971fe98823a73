"""What the selector needs to know, measured the way it drives: closed loop, each mode's
tuned gait and the drive's speed loop, on real ground built into the model.

Two studies, each a set of :func:`~cpg_mj.studies.drive.run_course` batches on seeds the
drives do not use (:data:`STUDY_SEEDS`):

* :func:`ground_study`: per mode and per level of each kind of ground
  (:data:`GROUND_LEVELS`: slopes up and down, low friction, rough ground), a short course
  of :data:`FLAT_M` flat, :data:`FEATURE_M` of the feature, :data:`FLAT_M` flat, at one
  speed (each of :data:`GROUND_SPEEDS` in the drive study). A level is *passed* when every seed crosses the whole course
  without a fall by its time limit; the *ratio* is the energy per metre over the
  feature's stretch over the same mode's on the same stretch of an all-flat course (same
  seed), averaged over seeds.
* :func:`switch_study`: per speed in :data:`SWITCH_SPEEDS` and per ordered pair of modes
  that both reach it, a flat run at that speed that switches (instantly, as the drive
  does) at :data:`SWITCH_AT_S`, beside each mode run alone. A switch is *safe* at a speed
  when in every seed the robot stays upright and its mean speed over
  ``[SWITCH_AT_S + 2, SWITCH_AT_S + SWITCH_WINDOW_S]`` s is within ``max(0.05, 0.2 v)`` of
  the command; its *excess energy* is the work over ``[SWITCH_AT_S, SWITCH_AT_S +
  SWITCH_WINDOW_S]`` minus the distance covered times the new mode's own energy per
  metre over the same window (same seed). A pair is safe when it is safe at every speed
  both modes reach (at least one).

``experiments/drive_study.py`` runs both and writes ``drive_study.json``;
``experiments/drive_data.py --study`` puts them in a robot's drive data (``terrain`` and
``switches``).
"""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.metrics.physics import along_heading, path_length
from cpg_mj.studies.controllers import Fixed, Scripted
from cpg_mj.studies.course import FRICTION_RANGE, MAX_ROUGH_M, MAX_SLOPE_DEG, Course, Segment
from cpg_mj.studies.drive import run_course

GROUND_LEVELS = {"slope_up": (4.0, 8.0, 12.0, 16.0), "slope_down": (4.0, 8.0, 12.0, 16.0),
                 "friction": (0.6, 0.4, 0.25, 0.15), "rough": (0.01, 0.02, 0.03)}
LEVEL_RANGES = {"slope_up": (0.0, MAX_SLOPE_DEG), "slope_down": (0.0, MAX_SLOPE_DEG), "friction": FRICTION_RANGE,
                "rough": (0.0, MAX_ROUGH_M)}
"""The levels a course segment allows of each kind of ground (deg, deg, mu, m)."""
FLAT_M, FEATURE_M = 1.5, 3.0
GROUND_SPEED = 0.4
GROUND_SPEEDS = (0.2, 0.4)
"""The speeds of the ground study (``experiments/drive_study.py``): a mode's cost on a
slope changes with speed differently than on flat ground, so the ratio is measured at
two and interpolated in between."""
SWITCH_SPEEDS = (0.15, 0.4, 0.7)
SWITCH_AT_S, SWITCH_RUN_S, SWITCH_WINDOW_S = 8.0, 16.0, 6.0
STUDY_SEEDS = (100, 101, 102)


def ground_course(kind: str | None, level: float = 0.0, speed: float = GROUND_SPEED) -> Course:
    """Flat, feature, flat (``kind`` None: all flat)."""
    feat = {None: {}, "slope_up": {"slope_deg": level}, "slope_down": {"slope_deg": -level},
            "friction": {"friction": level}, "rough": {"rough_m": level}}[kind]
    name = "flat" if kind is None else f"{kind} {level:g}"
    return Course(name, (Segment(speed, length_m=FLAT_M), Segment(speed, length_m=FEATURE_M, **feat),
                         Segment(speed, length_m=FLAT_M)))


def _work(rec, k0: int, k1: int) -> float:
    """Actuator work (J) from sample ``k0`` to ``k1``, both included."""
    t = np.asarray(rec.t)
    return float(np.trapezoid(np.asarray(rec.power)[k0:k1 + 1], t[k0:k1 + 1]))


def stretch_energy(rec, x0: float, a: float, b: float) -> tuple[float, float] | None:
    """``(work J, distance m)`` while the torso is between ``a`` and ``b`` m of the course
    (None if it never got past ``b``)."""
    x = np.asarray(rec.torso_pos)[:, 0] - x0
    ka, kb = np.flatnonzero(x >= a), np.flatnonzero(x >= b)
    if not ka.size or not kb.size:
        return None
    k0, k1 = int(ka[0]), int(kb[0])
    dt = float(rec.t[1] - rec.t[0])
    return _work(rec, k0, k1), path_length(np.asarray(rec.torso_pos)[k0:k1 + 1], np.asarray(rec.torso_quat)[k0:k1 + 1], dt)


def _per_mode(res: dict, modes) -> dict:
    """``{mode: [(metrics row, recording), ...]}`` in seed order."""
    out = {m: [] for m in modes}
    for (name, _), row, rec in zip(res["jobs"], res["metrics"], res["recordings"]):
        out[name.removeprefix("fixed ")].append((row, rec))
    return out


def ground_study(dc, data, modes, levels=None, speed: float = GROUND_SPEED, seeds=STUDY_SEEDS,
                 nthread: int = 0, say=None) -> dict:
    """Each mode on each level of ground (see the module docstring)."""
    levels = GROUND_LEVELS if levels is None else levels
    ctrls = [Fixed(m) for m in modes]
    a, b = FLAT_M, FLAT_M + FEATURE_M

    def run(kind, level):
        course = ground_course(kind, level, speed)
        res = run_course(dc, course, data, ctrls, nthread=nthread, seeds=seeds)
        x0 = res["ground"].x0
        return {m: [(r["upright"] and r["completed"], stretch_energy(rec, x0, a, b)) for r, rec in rows]
                for m, rows in _per_mode(res, modes).items()}

    flat = run(None, 0.0)
    out = {m: {"flat_j_per_m": [None if e is None else e[0] / e[1] for _, e in flat[m]],
               "flat_passed": all(ok for ok, _ in flat[m])} for m in modes}
    for kind, qs in levels.items():
        for q in qs:
            if say is not None:
                say(f"ground study: {kind} {q:g}")
            got = run(kind, q)
            for m in modes:
                ok = all(p for p, _ in got[m]) and out[m]["flat_passed"]
                ratios = [(e[0] / e[1]) / f for (_, e), f in zip(got[m], out[m]["flat_j_per_m"])
                          if e is not None and f is not None and e[1] > 0.05]
                out[m].setdefault(kind, []).append(
                    [float(q), bool(ok), float(np.mean(ratios)) if ratios and ok else math.nan])
    return {"speed_mps": speed, "seeds": list(seeds), "flat_m": FLAT_M, "feature_m": FEATURE_M,
            "levels": {k: list(v) for k, v in levels.items()}, "modes": out}


def _window(rec, t0: float, t1: float) -> tuple[float, float]:
    """``(work J, distance m along the heading)`` over ``[t0, t1]`` s."""
    t = np.asarray(rec.t)
    k0, k1 = int(np.searchsorted(t, t0)), min(int(np.searchsorted(t, t1)), len(t) - 1)
    d = float(along_heading(rec.torso_pos, rec.torso_quat, np.array([k0]), np.array([k1]))[0])
    return _work(rec, k0, k1), d


def switch_study(dc, data, modes, speeds=SWITCH_SPEEDS, seeds=STUDY_SEEDS, nthread: int = 0, say=None) -> dict:
    """Every switch between modes that reach each speed (see the module docstring)."""
    t_sw, w = SWITCH_AT_S, SWITCH_WINDOW_S
    per_speed = []
    for v in speeds:
        reach = [m for m in modes if data.curves[m].reaches(v)]
        if len(reach) < 2:
            continue
        if say is not None:
            say(f"switch study: {len(reach)} modes at {v:g} m/s")
        ctrls = [Fixed(m) for m in reach] + [Scripted(a, b, t_sw) for a in reach for b in reach if a != b]
        course = Course(f"switch at {v:g} m/s", (Segment(v, duration_s=SWITCH_RUN_S),))
        res = run_course(dc, course, data, ctrls, nthread=nthread, seeds=seeds)
        runs = {}
        for (name, seed), row, rec in zip(res["jobs"], res["metrics"], res["recordings"]):
            work, d = _window(rec, t_sw, t_sw + w)
            _, d_late = _window(rec, t_sw + 2.0, t_sw + w)
            steady = abs(d_late / (w - 2.0) - v) <= max(0.05, 0.2 * v)
            runs[(name, seed)] = {"upright": bool(row["upright"]), "steady": bool(steady), "work": work, "d": d}
        pairs = []
        for c in ctrls[len(reach):]:
            got, excess = [], []
            for seed in seeds:
                r, base = runs[(c.name, seed)], runs[(f"fixed {c.b}", seed)]
                got.append(r["upright"] and r["steady"] and base["upright"] and base["steady"])
                if base["d"] > 0.05:
                    excess.append(r["work"] - r["d"] * base["work"] / base["d"])
            pairs.append({"from": c.a, "to": c.b, "safe": bool(all(got)), "passed": int(sum(got)),
                          "excess_j": float(np.mean(excess)) if excess else math.nan})
        per_speed.append({"speed_mps": float(v), "modes": reach, "pairs": pairs,
                          "alone": {m: _alone(runs, m, seeds) for m in reach}})
    return {"seeds": list(seeds), "switch_at_s": t_sw, "window_s": w, "blend_cycles": dc.blend_cycles,
            "speeds": per_speed, "pairs": combine_switches(per_speed)}


def _alone(runs: dict, m: str, seeds) -> dict:
    """A mode run alone at a speed: upright and steady in every seed, and its energy per
    metre over the switch window (mean over seeds)."""
    rs = [runs[(f"fixed {m}", s)] for s in seeds]
    e = [r["work"] / r["d"] for r in rs if r["d"] > 0.05]
    return {"upright": all(r["upright"] for r in rs), "steady": all(r["steady"] for r in rs),
            "j_per_m": float(np.mean(e)) if e and all(r["upright"] for r in rs) else math.nan}


def combine_switches(per_speed: list[dict]) -> list[dict]:
    """Per ordered pair over the speeds both modes reach: safe at every one, mean excess."""
    by = {}
    for sp in per_speed:
        for p in sp["pairs"]:
            by.setdefault((p["from"], p["to"]), []).append(p)
    out = []
    for (a, b), ps in sorted(by.items()):
        ex = [p["excess_j"] for p in ps if math.isfinite(p["excess_j"])]
        out.append({"from": a, "to": b, "safe": all(p["safe"] for p in ps), "speeds": len(ps),
                    "excess_j": float(np.mean(ex)) if ex else math.nan})
    return out
