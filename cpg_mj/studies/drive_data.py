"""What the selector knows of a robot: each mode's CoT(v) curve and gaits, the safe
switches and their cost, and the ground each mode is safe on.

One JSON file per robot (``cpg_mj/data/drive/<robot>.json``, made by
``experiments/drive_data.py`` from stored runs, each source's command, commit and file
hash kept under ``provenance``):

``curves``
    per mode, from ``cpg-mj evaluate --gaits`` (tuned gaits, fresh seeds): the target
    speeds, whether the mode was eligible there (upright, on speed, on heading), its cost of
    transport (mean and 95% half-width) and its tuned gait. A mode *reaches* ``v`` when
    ``v`` lies between two neighbouring eligible speeds (or on one). Its CoT at ``v`` is
    interpolated linearly in speed on log CoT (so monotone between measured speeds, and
    positive), and so is the interval's relative width; its gait's parameters
    (hip amplitude, knee lift, duty factor, frequency) linearly in speed.
``switches``
    per ordered pair, from ``cpg-mj transitions``: safe or not (``style`` instant) and the
    measured excess energy of the switch (J).
``switch_blend_cycles``
    the gait cycles over which the measured switches blended the old mode into the new
    one (0: instant; the drive study's switches are made as the drive makes them). A drive
    refuses data measured with another blend than its own (``--blend``).
``ground``
    per mode, from ``cpg-mj evaluate --scenario all``: the lowest friction, the steepest
    slope up and down, the largest rough amplitude and the push dv50 per direction it
    passed. A mode is safe on a segment when the segment's ground is within those limits
    by :data:`MARGINS` (a flat segment at the floor's friction without pushes is safe for
    every mode).
``closed_loop`` (optional)
    per mode, its energy per metre on flat ground at some speeds, measured in the drive
    study the way the selector drives (speed and heading loops). The curve's prediction
    is scaled by the measured over the predicted, interpolated in speed (the curve gives
    the shape, the closed-loop runs the level).
``terrain`` (optional; replaces ``ground`` for slopes, friction and rough ground)
    per mode, from ``experiments/drive_study.py`` (:func:`cpg_mj.studies.course_study.ground_study`:
    the mode's tuned gait and speed loop on short courses of real terrain): per kind
    (``slope_up``, ``slope_down``, ``friction``, ``rough``) the levels tried, whether every
    seed crossed without a fall, and the energy per metre on the feature over the same
    stretch of flat ground, at each speed of the study. A mode is safe up to the last
    level of an unbroken run of levels passed at every speed, from the easiest; its energy
    there is the flat curve's times the ratio, interpolated linearly in the level (1 on
    flat ground) and then in speed (held beyond the speeds measured). On low friction a ratio below 1
    (measured for some modes: a trot crosses ice at a lower frequency and power) is not
    counted as a saving: it is read as 1 until it is explained.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from cpg_mj.robots.legs import LegMapping
from cpg_mj.sim.config import MAX_BLEND_CYCLES
from cpg_mj.studies.course import Course, Segment
from cpg_mj.studies.terrain import GROUNDS
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

G = 9.81
SHIPPED = Path(__file__).resolve().parent.parent / "data" / "drive"
MARGINS = {"friction": 0.05, "slope_deg": 2.0, "rough_frac": 0.8, "push_frac": 0.8}
"""How far inside a mode's measured limits a segment must be: friction at least 0.05
above the lowest it passed, slopes 2 deg below, rough and pushes at most 80% of its
limits."""

TERRAIN_KINDS = ("slope_up", "slope_down", "friction", "rough")


def _by_speed(t: dict, kind: str) -> dict:
    """``{speed: {level: (passed, ratio)}}`` of ``kind`` (rows ``[level, passed, ratio,
    speed]``; a row without a speed is of speed NaN)."""
    out: dict = {}
    for row in t.get(kind, []):
        v = float(row[3]) if len(row) > 3 else math.nan
        out.setdefault(v, {})[float(row[0])] = (bool(row[1]), float(row[2]))
    return out


def _run(t: dict, kind: str) -> list:
    """The unbroken run of levels of ``kind`` passed at every measured speed, from the
    easiest, easiest first."""
    by = _by_speed(t, kind)
    if not by:
        return []
    levels = sorted(set.intersection(*(set(d) for d in by.values())), key=lambda q: -q if kind == "friction" else q)
    out = []
    for q in levels:
        if not all(d[q][0] for d in by.values()):
            break
        out.append(q)
    return out


def terrain_limit(t: dict, kind: str) -> float:
    """The hardest level of ``kind`` passed with every easier one at every speed measured
    (friction: the lowest)."""
    run = _run(t, kind)
    if kind == "friction":
        return run[-1] if run else math.inf
    return run[-1] if run else 0.0


def terrain_ratio(t: dict, kind: str, q: float, v: float | None = None) -> float:
    """The energy ratio at level ``q``, interpolated in the level at each measured speed,
    then linearly in speed (``v``; held beyond the slowest and fastest)."""
    run = _run(t, kind)
    if not run:
        return 1.0
    by = _by_speed(t, kind)
    speeds = sorted(by)
    at = []
    for sp in speeds:
        rs = [by[sp][x][1] for x in run]
        if kind == "friction":  # 1 at mu 1 (or just above the easiest level), the levels below
            xs, ys = run[::-1], rs[::-1]
            at.append(float(np.interp(q, xs + [max(1.0, xs[-1] + 0.05)], ys + [1.0])))
        else:
            at.append(float(np.interp(q, [0.0] + run, [1.0] + rs)))
    if len(at) == 1 or v is None or any(math.isnan(sp) for sp in speeds):
        return at[0]
    return float(np.interp(v, speeds, at))


class DriveDataError(CpgMjError, ValueError):
    """A drive data file that cannot be used."""


@dataclasses.dataclass(frozen=True)
class ModeCurve:
    """One mode's measured speeds, CoT and gaits (see the module docstring)."""

    mode: str
    speeds: np.ndarray
    eligible: np.ndarray
    cot: np.ndarray
    cot_ci: np.ndarray
    gaits: tuple[dict, ...]

    def _bracket(self, v: float):
        s, ok = self.speeds, self.eligible
        for j in range(len(s)):
            if ok[j] and abs(v - s[j]) < 1e-9:
                return j, j, 0.0
        for j in range(len(s) - 1):
            if ok[j] and ok[j + 1] and s[j] <= v <= s[j + 1]:
                return j, j + 1, (v - s[j]) / (s[j + 1] - s[j])
        return None

    def reaches(self, v: float) -> bool:
        return self._bracket(v) is not None

    @property
    def range(self) -> tuple[float, float] | None:
        """Slowest and fastest eligible speed, or None."""
        s = self.speeds[self.eligible]
        return (float(s.min()), float(s.max())) if s.size else None

    def cot_at(self, v: float) -> tuple[float, float] | None:
        """``(CoT, 95% half-width)`` at ``v`` m/s, or None where the mode does not reach it."""
        b = self._bracket(v)
        if b is None:
            return None
        i, j, u = b
        lc = (1 - u) * math.log(self.cot[i]) + u * math.log(self.cot[j])
        rel = (1 - u) * self.cot_ci[i] / self.cot[i] + u * self.cot_ci[j] / self.cot[j]
        c = math.exp(lc)
        return c, c * rel

    def gait_at(self, v: float) -> tuple[LegMapping, float]:
        """The mode's gait for ``v``: mapping and feed-forward frequency (Hz). Parameters are
        interpolated between the nearest eligible speeds (or all, if none is); outside
        them the mapping is the nearest one's and the frequency scales with ``v``."""
        idx = np.flatnonzero(self.eligible) if self.eligible.any() else np.arange(len(self.speeds))
        s = self.speeds[idx]
        gs = [self.gaits[k] for k in idx]
        keys = ("hip_amplitude", "knee_lift", "duty_factor")
        vals = {k: float(np.interp(v, s, [g[k] for g in gs])) for k in keys}
        f = np.array([g["frequency_hz"] for g in gs])
        if v < s[0]:
            hz = f[0] * v / s[0]
        elif v > s[-1]:
            hz = f[-1] * v / s[-1]
        else:
            hz = float(np.interp(v, s, f))
        return LegMapping(**vals, shape=gs[0].get("shape", "warped")), float(hz)


@dataclasses.dataclass(frozen=True)
class DriveData:
    """Everything the selector knows of one robot (see the module docstring)."""

    robot: str
    mass_kg: float
    curves: dict
    switches: dict  # (from, to) -> {"safe": bool, "excess_j": float}
    ground: dict  # mode -> limits
    provenance: dict = dataclasses.field(default_factory=dict, compare=False)
    terrain: dict = dataclasses.field(default_factory=dict)  # mode -> kind -> [[level, passed, ratio], ...]
    closed_loop: dict = dataclasses.field(default_factory=dict)  # mode -> [[speed, J/m], ...] on flat ground
    ground_build: str = "boxes"  # the course ground the drive study ran on (terrain.GROUNDS)
    switch_blend_cycles: float = 0.0  # the blend (gait cycles) the switches were measured with

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(self.curves)

    @property
    def safe(self) -> set:
        return {k for k, v in self.switches.items() if v["safe"]}

    def switch_cost(self, route: list[str]) -> float:
        """Measured excess energy of a chain of switches (J; a switch measured to save energy
        counts as free: no saving is counted on a switch)."""
        return float(sum(max(0.0, self.switches[(a, b)]["excess_j"]) for a, b in zip(route, route[1:])))

    def energy_per_m(self, mode: str, v: float, seg: Segment | None = None) -> tuple[float, float] | None:
        """Predicted ``(J/m, 95% half-width)`` of ``mode`` at ``v`` on ``seg``'s ground (flat
        when None), or None: the curve's, times its closed-loop factor and the terrain ratio
        where measured."""
        c = self.curves[mode].cot_at(v)
        if c is None:
            return None
        r = self.closed_loop_factor(mode, v) * (1.0 if seg is None else self.ground_ratio(mode, seg))
        return c[0] * self.mass_kg * G * r, c[1] * self.mass_kg * G * r

    def closed_loop_factor(self, mode: str, v: float) -> float:
        """Measured closed-loop energy per metre on flat ground over the curve's, at the
        speeds measured (where the curve reaches them), interpolated linearly in speed and
        held beyond (1 where not measured)."""
        pts = []
        for sp, e in sorted(self.closed_loop.get(mode, [])):
            c = self.curves[mode].cot_at(sp)
            if c is not None and math.isfinite(e) and e > 0:
                pts.append((sp, e / (c[0] * self.mass_kg * G)))
        if not pts:
            return 1.0
        return float(np.interp(v, [p[0] for p in pts], [p[1] for p in pts]))

    def ground_ratio(self, mode: str, seg: Segment, floor_mu: float | None = None) -> float:
        """Measured energy on ``seg``'s ground over flat ground at its speed (1 where not
        measured)."""
        v = seg.speed_mps
        t = self.terrain.get(mode)
        if not t:
            return 1.0
        r = 1.0
        if seg.slope_deg:
            r *= terrain_ratio(t, "slope_up" if seg.slope_deg > 0 else "slope_down", abs(seg.slope_deg), v)
        if seg.rough_m:
            r *= terrain_ratio(t, "rough", seg.rough_m, v)
        if seg.friction is not None and (floor_mu is None or seg.friction < floor_mu):
            r *= max(1.0, terrain_ratio(t, "friction", seg.friction, v))  # no saving counted on slippery ground
        return r

    def safe_on(self, mode: str, seg: Segment, floor_mu: float | None = None) -> bool:
        """Whether ``mode`` is within its measured limits on ``seg``'s ground."""
        lim = self.ground.get(mode)
        t = self.terrain.get(mode)
        low_mu = seg.friction is not None and (floor_mu is None or seg.friction < floor_mu)
        if t:
            if seg.slope_deg > 0 and not seg.slope_deg <= terrain_limit(t, "slope_up"):
                return False
            if seg.slope_deg < 0 and not -seg.slope_deg <= terrain_limit(t, "slope_down"):
                return False
            if seg.rough_m > 0 and not seg.rough_m <= terrain_limit(t, "rough"):
                return False
            if low_mu and not seg.friction >= terrain_limit(t, "friction"):
                return False
            if not seg.pushes:
                return True
        if lim is None:
            return seg.flat and not low_mu and not seg.pushes
        if not t:
            if low_mu and not (seg.friction >= lim["friction_lowest"] + MARGINS["friction"]):
                return False
            if seg.slope_deg > 0 and not (seg.slope_deg <= lim["slope_up_deg"] - MARGINS["slope_deg"]):
                return False
            if seg.slope_deg < 0 and not (-seg.slope_deg <= lim["slope_down_deg"] - MARGINS["slope_deg"]):
                return False
            if seg.rough_m > 0 and not (seg.rough_m <= MARGINS["rough_frac"] * lim["rough_m"]):
                return False
        for p in seg.pushes:
            if not (p.dv_mps <= MARGINS["push_frac"] * lim["push_dv50_mps"].get(p.direction, math.nan)):
                return False
        return True

    def to_dict(self) -> dict:
        return {
            "robot": self.robot, "mass_kg": self.mass_kg,
            "curves": {m: {"speeds_mps": c.speeds.tolist(), "eligible": c.eligible.tolist(), "cot": c.cot.tolist(),
                           "cot_ci95": c.cot_ci.tolist(), "gaits": list(c.gaits)} for m, c in self.curves.items()},
            "switches": [{"from": a, "to": b, **v} for (a, b), v in sorted(self.switches.items())],
            "ground": io.json_safe(self.ground),
            "margins": MARGINS, "terrain": io.json_safe(self.terrain),
            "closed_loop": io.json_safe(self.closed_loop), "ground_build": self.ground_build,
            "switch_blend_cycles": self.switch_blend_cycles, "provenance": self.provenance,
        }

    @classmethod
    def from_dict(cls, d: dict, where: str) -> "DriveData":
        try:
            curves = {}
            for m, c in d["curves"].items():
                sp = np.array(c["speeds_mps"], dtype=float)
                cur = ModeCurve(str(m), sp, np.array(c["eligible"], dtype=bool), np.array(c["cot"], dtype=float),
                                np.array(c["cot_ci95"], dtype=float), tuple(dict(g) for g in c["gaits"]))
                n = len(sp)
                if not (n >= 1 and len(cur.eligible) == len(cur.cot) == len(cur.cot_ci) == len(cur.gaits) == n
                        and np.all(np.diff(sp) > 0) and np.all(cur.cot[cur.eligible] > 0)):
                    raise ValueError(f"mode {m}: speeds must increase and match cot, eligible and gaits")
                curves[str(m)] = cur
            switches = {(str(p["from"]), str(p["to"])): {"safe": bool(p["safe"]), "excess_j": float(p["excess_j"])}
                        for p in d["switches"]}
            ground = io.decode_non_finite(d["ground"])
            terrain = {str(m): {str(k): [[float(x[0]), bool(x[1]), float(x[2])] + [float(y) for y in x[3:4]]
                                         for x in levels]
                                for k, levels in kinds.items() if k in TERRAIN_KINDS}
                       for m, kinds in io.decode_non_finite(d.get("terrain", {})).items()}
            closed = {str(m): [[float(a), float(b)] for a, b in pts]
                      for m, pts in io.decode_non_finite(d.get("closed_loop", {})).items()}
            mass = float(d["mass_kg"])
            build = str(d.get("ground_build", "boxes"))
            if build not in GROUNDS:
                raise ValueError(f"ground_build {build!r} is not one of {', '.join(GROUNDS)}")
            blend = float(d.get("switch_blend_cycles", 0.0))
            if not 0.0 <= blend <= MAX_BLEND_CYCLES:
                raise ValueError(f"switch_blend_cycles must be in [0, {MAX_BLEND_CYCLES:g}], got {blend:g}")
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise DriveDataError(f"{where}: not a drive data file ({e})") from None
        if not curves or not mass > 0:
            raise DriveDataError(f"{where}: no curves or no mass")
        return cls(str(d.get("robot", "")), mass, curves, switches, ground, d.get("provenance", {}), terrain, closed,
                   build, blend)


def read_drive_data(path) -> DriveData:
    doc = io.read_json(path, f"drive data {path}", DriveDataError)
    if not isinstance(doc, dict):
        raise DriveDataError(f"drive data {path}: not an object")
    return DriveData.from_dict(doc, f"drive data {path}")


def shipped_path(robot_name: str) -> Path:
    return SHIPPED / f"{io.file_name_part(robot_name)}.json"


def check_course(data: DriveData, course: Course, modes, floor_mu: float | None) -> None:
    """Refuse a course with a segment no mode can traverse (before any simulation): none of
    ``modes`` both reaches its speed and is safe on its ground."""
    for j, seg in enumerate(course.segments):
        ok = [m for m in modes if data.curves[m].reaches(seg.speed_mps) and data.safe_on(m, seg, floor_mu)]
        if not ok:
            reach = [m for m in modes if data.curves[m].reaches(seg.speed_mps)]
            pushed = "" if not seg.pushes else f" with {len(seg.pushes)} push{'es' if len(seg.pushes) > 1 else ''}" + (
                f" (no push limits measured for {data.robot}: `cpg-mj evaluate --scenario all`, then "
                "experiments/drive_data.py --scenarios)" if all(m not in data.ground for m in reach) else "")
            why = (f"no mode reaches {seg.speed_mps:g} m/s" if not reach else
                   f"the modes reaching {seg.speed_mps:g} m/s ({', '.join(reach)}) are not safe on "
                   f"{seg.ground_text()}{pushed}")
            raise DriveDataError(f"course {course.name}: segment {j + 1} cannot be traversed: {why} "
                                 f"(measured speeds and limits of {data.robot})")


# ------------------------------------------------------------------------------ building
def curves_from_matched(docs: list[dict]) -> tuple[dict, float]:
    """Per mode curves from ``matched.json`` documents (any speeds; later files win a tie)."""
    rows = {}
    mass = math.nan
    for doc in docs:
        for sp in doc["speeds"]:
            for r in sp["rows"]:
                rows[(r["mode"], float(r["speed_target_mps"]))] = r
        mass = float(doc.get("mass_kg", mass)) if "mass_kg" in doc else mass
    curves = {}
    for m in dict.fromkeys(k[0] for k in rows):
        speeds = sorted(v for (mm, v) in rows if mm == m)
        rs = [rows[(m, v)] for v in speeds]
        elig = [bool(r["eligible"]) for r in rs]
        cot = [float(r["cot"][0]) if r["upright"] else math.nan for r in rs]
        ci = [float(r["cot"][1]) if r["upright"] else math.nan for r in rs]
        gaits = [{k: r["gait"][k] for k in ("frequency_hz", "hip_amplitude", "knee_lift", "duty_factor", "shape")}
                 for r in rs]
        elig = [e and math.isfinite(c) and c > 0 for e, c in zip(elig, cot)]
        curves[m] = ModeCurve(m, np.array(speeds), np.array(elig), np.nan_to_num(np.array(cot), nan=0.0),
                              np.nan_to_num(np.array(ci), nan=0.0), tuple(gaits))
    return curves, mass


def switches_from_transitions(doc: dict, style: str = "instant") -> dict:
    out = {}
    for p in doc["pairs"]:
        if p["style"] == style and not p["control"]:
            out[(p["from"], p["to"])] = {"safe": bool(p["safe"]), "excess_j": float(p["excess_work_j_mean"])}
    return out


def ground_from_robustness(doc: dict) -> dict:
    """Per mode limits from a suite's ``robustness.json`` (NaN: never passed the easiest level)."""
    sc = doc["scenarios"]
    out = {}
    modes = list(sc["friction"]["thresholds"])
    for m in modes:
        def val(name, key, m=m):
            v = sc[name]["thresholds"][m][key]["value"]
            return math.nan if v in (None, "nan") else float(v)
        out[m] = {"friction_lowest": val("friction", "lowest"), "slope_up_deg": val("slope", "up"),
                  "slope_down_deg": val("slope", "down"), "rough_m": val("rough", "largest"),
                  "push_dv50_mps": {d: val("push", d) for d in ("+x", "-x", "+y", "-y")}}
    return out


def switches_from_study(doc: dict, modes) -> dict:
    """Every ordered pair of ``modes`` from a drive study's switches (``drive_study.json``):
    safe and its excess energy where measured, unsafe where not."""
    got = {(p["from"], p["to"]): p for p in doc["switches"]["pairs"]}
    out = {}
    for a in modes:
        for b in modes:
            if a != b:
                p = got.get((a, b))
                ex = float(p["excess_j"]) if p is not None and math.isfinite(p["excess_j"]) else 0.0
                out[(a, b)] = {"safe": bool(p is not None and p["safe"]), "excess_j": ex}
    return out


def closed_loop_from_study(doc: dict) -> dict:
    """Per mode, ``[[speed, J/m], ...]``: its closed-loop energy per metre on flat ground
    in a drive study (the ground study's flat courses and the switch study's runs alone,
    averaged where both measured a speed)."""
    got: dict = {}
    for g in study_grounds(doc):
        for m, rows in g["modes"].items():
            e = [x for x in rows["flat_j_per_m"] if x is not None]
            if rows["flat_passed"] and e:
                got.setdefault(m, {}).setdefault(float(g["speed_mps"]), []).append(float(np.mean(e)))
    for sp in doc.get("switches", {}).get("speeds", []):
        for m, a in sp["alone"].items():
            e = a.get("j_per_m", math.nan)
            if a["upright"] and a["steady"] and e is not None and math.isfinite(e):
                got.setdefault(m, {}).setdefault(float(sp["speed_mps"]), []).append(float(e))
    return {m: [[v, float(np.mean(es))] for v, es in sorted(by.items())] for m, by in got.items()}


def study_grounds(doc: dict) -> list[dict]:
    """A drive study's ground studies, one per speed (an older study holds one, not a list)."""
    g = doc.get("ground", [])
    return g if isinstance(g, list) else [g]


def study_ground_build(doc: dict) -> str:
    """The course ground a drive study ran on (``boxes`` for a study that does not say)."""
    return str(doc.get("ground_build", "boxes"))


def _same(a, b) -> bool:
    """Equal as stored: numbers bit for bit, a NaN (or its ``"nan"`` text) equal to a NaN."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    nan = lambda x: x == "nan" or (isinstance(x, float) and math.isnan(x))  # noqa: E731
    return (nan(a) and nan(b)) or a == b


def merge_studies(docs: list[dict]) -> dict:
    """One drive study from several of the same robot, modes and seeds (``drive_study.py``
    runs with ``--only``, ``--ground-speeds``, ``--levels``): the ground at every speed any
    of them measured, with every level any of them measured there, and the one switch
    study. A cell two studies both measured must be the same in both, bit for bit, and
    every speed must end with the same levels (a full grid), else :class:`DriveDataError`."""
    first = docs[0]
    if any(d.get("robot") != first.get("robot") or set(d.get("modes", ())) != set(first.get("modes", ()))
           for d in docs):
        raise DriveDataError("the drive studies must be of the same robot and modes")
    builds = {study_ground_build(d) for d in docs}
    if len(builds) > 1:
        raise DriveDataError(f"the drive studies ran on different grounds ({', '.join(sorted(builds))})")
    switched = [d for d in docs if "switches" in d]
    if len(switched) > 1:
        raise DriveDataError("more than one drive study has a switch study: give one")
    by: dict = {}
    for d in docs:
        for g in study_grounds(d):
            _merge_ground(by.setdefault(float(g["speed_mps"]), {}), g)
    kinds = sorted({k for g in by.values() for k in g["levels"]})
    for k in kinds:
        every = sorted(set().union(*(g["levels"].get(k, ()) for g in by.values())))
        for v in sorted(by):
            missing = [q for q in every if q not in by[v]["levels"].get(k, ())]
            if missing:
                raise DriveDataError(f"{k} {missing[0]:g} is not measured at {v:g} m/s, though at another speed: "
                                     "measure every level at every speed")
    out = {"robot": first.get("robot"), "modes": first.get("modes", []),
           "command": " + ".join(d.get("command", "?") for d in docs), "ground_build": builds.pop()}
    if by:
        out["ground"] = [by[v] for v in sorted(by)]
    if switched:
        out["switches"] = switched[0]["switches"]
    return out


def _merge_ground(into: dict, g: dict) -> None:
    """Add one ground study ``g`` (one speed) into ``into`` (the same speed)."""
    v = float(g["speed_mps"])
    if not into:
        into.update({k: g.get(k) for k in ("speed_mps", "seeds", "flat_m", "feature_m")}, levels={}, modes={})
    elif any(not _same(into[k], g.get(k)) for k in ("seeds", "flat_m", "feature_m")):
        raise DriveDataError(f"the drive studies at {v:g} m/s differ in their seeds or course")
    for k, qs in g["levels"].items():
        have = into["levels"].setdefault(k, [])
        have.extend(q for q in qs if q not in have)
        have.sort(reverse=(k == "friction"))
    for m, rows in g["modes"].items():
        mine = into["modes"].setdefault(m, {"flat_j_per_m": rows["flat_j_per_m"], "flat_passed": rows["flat_passed"]})
        if not (_same(mine["flat_j_per_m"], rows["flat_j_per_m"]) and mine["flat_passed"] == rows["flat_passed"]):
            raise DriveDataError(f"the drive studies disagree on {m}'s flat ground at {v:g} m/s: "
                                 "not the same code, gaits or seeds")
        for k in g["levels"]:
            cells = {float(r[0]): r for r in mine.setdefault(k, [])}
            for r in rows.get(k, []):
                old = cells.get(float(r[0]))
                if old is not None and not _same(list(old), list(r)):
                    raise DriveDataError(f"the drive studies disagree on {m} at {k} {r[0]:g}, {v:g} m/s")
                cells[float(r[0])] = r
            mine[k] = [cells[q] for q in into["levels"][k] if q in cells]


def terrain_from_study(doc: dict) -> dict:
    """Per mode and kind of ground, ``[[level, passed, ratio, speed], ...]`` from a drive
    study (its ground at one or more speeds)."""
    out: dict = {}
    for g in study_grounds(doc):
        for m, rows in g["modes"].items():
            for k in TERRAIN_KINDS:
                for r in rows.get(k, []):
                    out.setdefault(m, {}).setdefault(k, []).append(list(r[:3]) + [float(g["speed_mps"])])
    return out
