"""Controllers on a course: which mode now, at what gait frequency.

Every controller closes the same speed loop (:class:`SpeedLoop`) around its mode's gait,
and every switch blends over the drive's ``blend_cycles`` (:mod:`cpg_mj.studies.drive`);
they differ only in how they choose the mode:

* :class:`Fixed`: one mode throughout.
* :class:`Threshold`: walk below ``v1``, trot from ``v1``, gallop from ``v2`` (the
  commanded speed), switching at once at the thresholds, with no safety check: the way
  model-based controllers such as mujoco_mpc's quadruped pick a gait.
* :class:`Selector`: plans over the map. For every mode it predicts the energy per metre
  of each remaining segment (the mode's CoT curve at the segment's speed times its
  measured ground ratio; not eligible where it does not reach the speed or is not safe on
  the ground) and, by dynamic programming over the segments, the least energy from here
  to the course's end with each switch paid at its measured cost along a safe route
  (:func:`~cpg_mj.studies.routes.safe_route`, any number of hops). So it does not enter
  a mode from which the rest of the course cannot be reached cheaply. It leaves a mode
  that reaches the command and is safe only when the plan through another mode saves
  more than the two modes' 95% intervals over the rest of the segment, and not within a
  dwell of its last switch; a mode switched to is held for the dwell, so its plan pays
  the dwell in it (:meth:`Selector.entered`: a short stay in a mode that is cheap only
  as a way to a third is not worth it when the dwell must then be spent there); a route
  under way goes on to its next hop after ``hop_s``. A
  mode that cannot reach the command or is unsafe on the ground ahead is left for the
  best one with a safe route (never stays while one exists). Once the next segment's
  ground is within :data:`LOOKAHEAD_M` and is harder for the mode in use, the plan starts
  there (the switch is made before the robot is on it); onto easier ground it waits until
  the ground :data:`BEHIND_M` behind the torso is the torso's (the hind feet are on it).
* :class:`Scripted`: one mode, then another at a set time (the switch study).

**The speed loop.** The gait (mapping and feed-forward frequency) is the mode's tuned gait
at the commanded speed (:meth:`~cpg_mj.studies.drive_data.ModeCurve.gait_at`); a PI loop
on the measured speed (the torso's displacement along its heading over the last gait
cycle, per second: what a robot's state estimate gives) corrects the frequency:
``f = f_ff + kp (f_ff / v) e + I``, ``dI/dt = ki (f_ff / v) e``, with ``e`` the command
minus the measured speed, the frequency held in ``[max(F_MIN_HZ, TRIM_FLOOR f_ff), ceiling]`` (the integral
stops while it is held) and changed at most ``max_rate_hz_s``. A switch resets ``I``.

**The heading loop.** The CPG network has no steering input and an open-loop gait's
heading drifts (on a ramp a robot turns downhill), so every controller also closes the same
heading loop (:func:`heading_turn`): a differential hip swing (``turn``, left legs scaled by
``1 - turn``, right by ``1 + turn``) proportional to the error between the torso's yaw and
a wanted heading that points back to the course's centre line.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.studies.course import Course
from cpg_mj.studies.drive_data import DriveData
from cpg_mj.studies.routes import safe_route

DECISION_S = 0.1
"""Time between two decisions of every controller (s): 10 control steps at 100 Hz."""

LOOKAHEAD_M = 0.5
"""How far ahead of the torso the selector reads the map (m): about one body length."""

BEHIND_M = 0.3
"""How far behind the torso the hind feet may still be (m): while the ground there is not
the torso's, the selector makes no switch for energy."""

F_MIN_HZ = 0.3

TRIM_FLOOR = 0.5
"""The loop trims the feed-forward frequency, never below this share of it: at a ramp's
crest the speed measured over the last cycle still holds the ramp's speed, and an
integral with no floor there drives the gait to a near stop with the hind feet on the
ramp (the robot stalls and slides back)."""


@dataclasses.dataclass
class SpeedLoop:
    """The PI speed loop of one simulation (see the module docstring)."""

    kp: float
    ki: float
    ceiling_hz: float
    max_rate_hz_s: float
    integral: float = 0.0
    f: float | None = None

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, f_ff: float, v_cmd: float, v_meas: float | None, dt: float) -> float:
        gain = f_ff / max(v_cmd, 0.05)
        e = 0.0 if v_meas is None or not math.isfinite(v_meas) else v_cmd - v_meas
        integral = self.integral + self.ki * gain * e * dt
        f = f_ff + self.kp * gain * e + integral
        held = min(max(f, F_MIN_HZ, TRIM_FLOOR * f_ff), self.ceiling_hz)
        if held == f:
            self.integral = integral
        if self.f is not None:
            step = self.max_rate_hz_s * dt
            held = min(max(held, self.f - step), self.f + step)
        self.f = float(round(held, 9))
        return self.f


HEADING_GAIN = 1.0
"""Turn per radian of heading error (:meth:`~cpg_mj.sim.simulation.Simulation.steer`'s
``turn``): a turn of 0.2 yaws our robot by about 6 deg/s."""
LATERAL_GAIN = 0.5
"""Heading wanted per metre off the course's centre line (rad/m), toward it."""
MAX_HEADING_RAD = 0.35
MAX_TURN = 0.3


def heading_turn(yaw: float, y: float) -> float:
    """The heading loop: the turn that brings the robot back onto the course's centre line
    (``y`` m to its left) and along it (``yaw`` rad from the course's direction)."""
    want = -min(max(LATERAL_GAIN * y, -MAX_HEADING_RAD), MAX_HEADING_RAD)
    err = math.remainder(want - yaw, 2.0 * math.pi)
    return float(round(min(max(HEADING_GAIN * err, -MAX_TURN), MAX_TURN), 9))


@dataclasses.dataclass(frozen=True)
class Situation:
    """What a controller sees at a decision."""

    t: float
    x: float  # m from the course's start, horizontal
    segment: int
    speed: float  # commanded, m/s
    remaining_m: float  # left of the commanded segment (clock: speed x time left)
    ahead: tuple[int, ...]  # segments whose ground is under [x, x + LOOKAHEAD_M]
    straddling: bool = False  # the ground BEHIND_M behind the torso is not the torso's


def situation(course: Course, t: float, x: float) -> Situation:
    j = int(course.segment_at(t, x))
    seg = course.segments[j]
    if course.by_clock[j]:
        remaining = seg.speed_mps * max(0.0, float(course.starts_s[j]) + seg.duration - t)
    else:
        remaining = max(0.0, float(course.starts_m[j]) + seg.length - x)
    g0, g1 = int(course.ground_at(x)), int(course.ground_at(x + LOOKAHEAD_M))
    straddling = int(course.ground_at(x - BEHIND_M)) != g0
    return Situation(t, x, j, seg.speed_mps, remaining, tuple(range(g0, g1 + 1)), straddling)


class Fixed:
    def __init__(self, mode: str):
        self.mode = mode
        self.name = f"fixed {mode}"

    def first(self, s: Situation) -> str:
        return self.mode

    def decide(self, s: Situation, cur: str, last_switch: float, memo=None) -> str:
        return self.mode


class Threshold:
    def __init__(self, v1: float, v2: float):
        self.v1, self.v2 = v1, v2
        self.name = "threshold walk/trot/gallop"

    def first(self, s: Situation) -> str:
        return self.decide(s, "", -math.inf)

    def decide(self, s: Situation, cur: str, last_switch: float, memo=None) -> str:
        return "walk" if s.speed < self.v1 else ("trot" if s.speed < self.v2 else "gallop")


class Scripted:
    """Mode ``a`` until ``at_s``, then ``b``: one switch at a set time (the switch study)."""

    def __init__(self, a: str, b: str, at_s: float):
        self.a, self.b, self.at_s = a, b, float(at_s)
        self.name = f"switch {a}->{b}"

    def first(self, s: Situation) -> str:
        return self.a

    def decide(self, s: Situation, cur: str, last_switch: float, memo=None) -> str:
        return self.b if s.t >= self.at_s - 1e-9 else self.a


class Selector:
    """The energy-per-metre selector with a plan over the map (see the module docstring)."""

    name = "selector"

    def __init__(self, data: DriveData, course: Course, among, dwell_s: float = 3.0, hop_s: float = 1.0,
                 floor_mu: float | None = None):
        self.data, self.course, self.among = data, course, list(among)
        self.dwell_s, self.hop_s, self.floor_mu = dwell_s, hop_s, floor_mu
        self._safe_cache: dict = {}
        self._cost_cache: dict = {}
        self._route_cache: dict = {}

    # -- what the map and the data say
    def safe_on(self, mode: str, ahead: tuple[int, ...]) -> bool:
        key = (mode, ahead)
        if key not in self._safe_cache:
            self._safe_cache[key] = all(self.data.safe_on(mode, self.course.segments[j], self.floor_mu) for j in ahead)
        return self._safe_cache[key]

    def cost(self, mode: str, j: int) -> tuple[float, float]:
        """Predicted ``(J/m, 95% half-width)`` of ``mode`` on segment ``j`` (inf: not eligible there)."""
        key = (mode, j)
        if key not in self._cost_cache:
            seg = self.course.segments[j]
            e = self.data.energy_per_m(mode, seg.speed_mps, seg) if self.safe_on(mode, (j,)) else None
            self._cost_cache[key] = (math.inf, math.inf) if e is None else e
        return self._cost_cache[key]

    def eligible(self, s: Situation) -> list[str]:
        """Modes that reach the command and are safe on the ground ahead, cheapest first."""
        ok = [m for m in self.among if self.data.curves[m].reaches(s.speed) and self.safe_on(m, s.ahead)]
        return sorted(ok, key=lambda m: (self.cost(m, s.segment)[0], self.among.index(m)))

    def route(self, cur: str, goal: str, ahead=None) -> list[str] | None:
        """A safe chain of switches (its inner modes safe on ``ahead``'s ground when given)."""
        key = (cur, goal, ahead)
        if key not in self._route_cache:
            among = [m for m in self.among if m in (cur, goal) or ahead is None or self.safe_on(m, ahead)]
            self._route_cache[key] = safe_route(self.data.safe, among, cur, goal)
        return self._route_cache[key]

    def _hop_cost(self, a: str, b: str) -> float:
        if a == b:
            return 0.0
        r = self.route(a, b)
        return math.inf if r is None else self.data.switch_cost(r)

    def plan(self, j0: int, first_m: float) -> dict:
        """Least predicted energy from segment ``j0`` (``first_m`` metres of it left) to the
        course's end, per mode on ``j0``, switches between segments paid at their measured
        cost (dynamic programming over the map's segments)."""
        segs = self.course.segments
        value = {m: 0.0 for m in self.among}
        for j in range(len(segs) - 1, j0 - 1, -1):
            length = first_m if j == j0 else segs[j].length
            nxt = value
            value = {}
            for m in self.among:
                e = self.cost(m, j)[0]
                if not math.isfinite(e):
                    value[m] = math.inf
                    continue
                later = 0.0 if j == len(segs) - 1 else min(self._hop_cost(m, n) + nxt[n] for n in self.among)
                value[m] = e * length + later
        return value

    def entered(self, m: str, j: int, left: float, plan: dict) -> float:
        """Least predicted energy to the course's end when ``m`` is entered now (on segment
        ``j``, ``left`` metres of it left; ``plan`` is :meth:`plan` from there): ``m`` is held
        for the dwell, across segment ends (it may be left earlier only where it is not
        eligible), and where the dwell ends the plan goes on in ``m`` or through a switch."""
        segs, hold, total, j0 = self.course.segments, self.dwell_s, 0.0, j
        then = lambda v: min(self._hop_cost(m, n) + v[n] for n in self.among)  # noqa: E731  (m or a switch)
        while True:
            e = self.cost(m, j)[0]
            if not math.isfinite(e):  # forced out here
                return total + then(plan if j == j0 else self.plan(j, left))
            d = hold * segs[j].speed_mps
            if d < left:
                return total + e * d + then(self.plan(j, left - d))
            total += e * left
            if j == len(segs) - 1:
                return total
            hold -= left / segs[j].speed_mps
            j, left = j + 1, segs[j + 1].length

    # -- the decision
    def first(self, s: Situation) -> str:
        e = self.eligible(s)
        if e:
            v = self.plan(s.segment, s.remaining_m)
            return min(e, key=lambda m: (v[m], self.among.index(m)))
        reach = [m for m in self.among if self.data.curves[m].reaches(s.speed)]
        return reach[0] if reach else self.among[0]

    def _where(self, s: Situation, cur: str) -> tuple[int, float]:
        """The segment the plan starts from: the next one once its ground is within the
        lookahead and is harder for the current mode (odometer segments), else the current
        one with what is left of it."""
        j = s.segment
        if not self.course.by_clock[j] and j + 1 < len(self.course.segments) and j + 1 in s.ahead:
            if self.cost(cur, j + 1)[0] / max(self.cost(cur, j)[0], 1e-9) > 1.0 + 1e-9 or \
                    not self.safe_on(cur, (j + 1,)):
                return j + 1, self.course.segments[j + 1].length
        return j, s.remaining_m

    def decide(self, s: Situation, cur: str, last_switch: float, memo=None) -> str:
        memo = {} if memo is None else memo
        since = s.t - last_switch
        hops = memo.get("route")
        if hops and hops[0] == cur and len(hops) > 1:  # a route under way: its next hop
            if since < self.hop_s:
                return cur
            if self.safe_on(hops[1], s.ahead):
                memo["route"] = hops[1:]
                return hops[1]
        memo.pop("route", None)
        e = self.eligible(s)
        j, left = self._where(s, cur)
        v = self.plan(j, left)
        options = [(self._hop_cost(cur, m) + self.entered(m, j, left, v), self.among.index(m), m) for m in e
                   if m != cur and self.route(cur, m, s.ahead) is not None]
        if cur not in e:  # must leave: the best mode with a safe route
            if since < self.hop_s or not options:
                return cur
            return self._go(cur, min(options)[2], s, memo)
        if since < self.dwell_s or not options or s.straddling:
            return cur
        best_cost, _, best = min(options)
        margin = (self.cost(cur, j)[1] + self.cost(best, j)[1]) * left
        if not math.isfinite(v[cur]) or v[cur] - best_cost > margin:
            return self._go(cur, best, s, memo)
        return cur

    def _go(self, cur: str, goal: str, s: Situation, memo: dict) -> str:
        r = self.route(cur, goal, s.ahead)
        memo["route"] = r[1:]
        return r[1]


def one_cycle_speed(pos: np.ndarray, quat: np.ndarray, k: int, f_hz: float, dt: float, along) -> float | None:
    """The torso's speed over the last gait cycle ending at sample ``k`` (None if too early)."""
    n = max(1, int(round(1.0 / (f_hz * dt))))
    if k - n < 0:
        return None
    return float(along(pos, quat, np.array([k - n]), np.array([k]))[0]) / (n * dt)
