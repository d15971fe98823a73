"""Controllers on a course: which mode now, at what gait frequency.

Every controller closes the same speed loop (:class:`SpeedLoop`) around its mode's gait;
they differ only in how they choose the mode:

* :class:`Fixed`: one mode throughout.
* :class:`Threshold`: walk below ``v1``, trot from ``v1``, gallop from ``v2`` (the
  commanded speed), switching at once at the thresholds, with no safety check: the way
  model-based controllers such as mujoco_mpc's quadruped pick a gait.
* :class:`Selector`: the mode with the least predicted energy per metre at the commanded
  speed among those safe on the ground under and just ahead of the robot (a map), reached
  along switches measured safe (:func:`~cpg_mj.studies.routes.safe_route`, any number of
  hops). It switches away from a mode that reaches the command and is safe only when the
  predicted saving over the rest of the segment exceeds the route's measured switch
  energy plus the predictions' 95% intervals over that distance, and not within a dwell
  of its last switch. A mode that cannot reach the command or is unsafe on the ground is
  left for the best one that can be reached (never stays while a safe route exists).

**The speed loop.** The gait (mapping and feed-forward frequency) is the mode's tuned gait
at the commanded speed (:meth:`~cpg_mj.studies.drive_data.ModeCurve.gait_at`); a PI loop
on the measured speed (the torso's displacement along its heading over the last gait
cycle, per second: what a robot's state estimate gives) corrects the frequency:
``f = f_ff + kp (f_ff / v) e + I``, ``dI/dt = ki (f_ff / v) e``, with ``e`` the command
minus the measured speed, the frequency held in ``[F_MIN_HZ, ceiling]`` (the integral
stops while it is held) and changed at most ``max_rate_hz_s``. A switch resets ``I``.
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

F_MIN_HZ = 0.3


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
        held = min(max(f, F_MIN_HZ), self.ceiling_hz)
        if held == f:
            self.integral = integral
        if self.f is not None:
            step = self.max_rate_hz_s * dt
            held = min(max(held, self.f - step), self.f + step)
        self.f = float(round(held, 9))
        return self.f


@dataclasses.dataclass(frozen=True)
class Situation:
    """What a controller sees at a decision."""

    t: float
    x: float  # m from the course's start, horizontal
    segment: int
    speed: float  # commanded, m/s
    remaining_m: float  # left of the commanded segment (clock: speed x time left)
    ahead: tuple[int, ...]  # segments whose ground is under [x, x + LOOKAHEAD_M]


def situation(course: Course, t: float, x: float) -> Situation:
    j = int(course.segment_at(t, x))
    seg = course.segments[j]
    if course.by_clock[j]:
        remaining = seg.speed_mps * max(0.0, float(course.starts_s[j]) + seg.duration - t)
    else:
        remaining = max(0.0, float(course.starts_m[j]) + seg.length - x)
    g0, g1 = int(course.ground_at(x)), int(course.ground_at(x + LOOKAHEAD_M))
    return Situation(t, x, j, seg.speed_mps, remaining, tuple(range(g0, g1 + 1)))


class Fixed:
    def __init__(self, mode: str):
        self.mode = mode
        self.name = f"fixed {mode}"

    def first(self, s: Situation) -> str:
        return self.mode

    def decide(self, s: Situation, cur: str, last_switch: float) -> str:
        return self.mode


class Threshold:
    def __init__(self, v1: float, v2: float):
        self.v1, self.v2 = v1, v2
        self.name = "threshold walk/trot/gallop"

    def first(self, s: Situation) -> str:
        return self.decide(s, "", -math.inf)

    def decide(self, s: Situation, cur: str, last_switch: float) -> str:
        return "walk" if s.speed < self.v1 else ("trot" if s.speed < self.v2 else "gallop")


class Selector:
    """The energy-per-metre selector (see the module docstring)."""

    name = "selector"

    def __init__(self, data: DriveData, course: Course, among, dwell_s: float = 3.0, hop_s: float = 1.0,
                 floor_mu: float | None = None):
        self.data, self.course, self.among = data, course, list(among)
        self.dwell_s, self.hop_s, self.floor_mu = dwell_s, hop_s, floor_mu
        self._safe_cache: dict = {}
        self.log: list = []

    def safe_on(self, mode: str, ahead: tuple[int, ...]) -> bool:
        key = (mode, ahead)
        if key not in self._safe_cache:
            self._safe_cache[key] = all(self.data.safe_on(mode, self.course.segments[j], self.floor_mu) for j in ahead)
        return self._safe_cache[key]

    def eligible(self, s: Situation) -> list[str]:
        """Modes that reach the command and are safe on the ground, cheapest first."""
        ok = [m for m in self.among if self.data.curves[m].reaches(s.speed) and self.safe_on(m, s.ahead)]
        return sorted(ok, key=lambda m: (self.data.energy_per_m(m, s.speed)[0], self.among.index(m)))

    def route(self, cur: str, goal: str, ahead) -> list[str] | None:
        """A safe chain of switches whose every mode is safe on the ground."""
        among = [m for m in self.among if m in (cur, goal) or self.safe_on(m, ahead)]
        return safe_route(self.data.safe, among, cur, goal)

    def first(self, s: Situation) -> str:
        e = self.eligible(s)
        if e:
            return e[0]
        reach = [m for m in self.among if self.data.curves[m].reaches(s.speed)]
        return reach[0] if reach else self.among[0]

    def decide(self, s: Situation, cur: str, last_switch: float) -> str:
        e = self.eligible(s)
        since = s.t - last_switch
        if cur not in e:  # must leave: the cheapest eligible mode with a safe route
            if since < self.hop_s:
                return cur
            for m in e:
                r = self.route(cur, m, s.ahead)
                if r is not None:
                    return r[1]
            return cur
        if since < self.dwell_s:
            return cur
        here, here_ci = self.data.energy_per_m(cur, s.speed)
        best, best_gain = cur, 0.0
        for m in e:
            if m == cur:
                continue
            r = self.route(cur, m, s.ahead)
            if r is None:
                continue
            there, there_ci = self.data.energy_per_m(m, s.speed)
            gain = (here - there) * s.remaining_m - self.data.switch_cost(r) - (here_ci + there_ci) * s.remaining_m
            if gain > best_gain:
                best, best_gain = r[1], gain
        return best


def one_cycle_speed(pos: np.ndarray, quat: np.ndarray, k: int, f_hz: float, dt: float, along) -> float | None:
    """The torso's speed over the last gait cycle ending at sample ``k`` (None if too early)."""
    n = max(1, int(round(1.0 / (f_hz * dt))))
    if k - n < 0:
        return None
    return float(along(pos, quat, np.array([k - n]), np.array([k]))[0]) / (n * dt)
