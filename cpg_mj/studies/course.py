"""Courses: a sequence of segments of commanded speed and ground, read from a TOML file.

.. code-block:: toml

    name = "climb"
    description = "flat, a 12 deg climb, flat"

    [[segment]]
    length_m = 3.0        # or duration_s = 20.0 (exactly one of the two)
    speed_mps = 0.4       # the commanded speed on this segment
    friction = 1.0        # sliding friction of the ground (default: the robot's floor)
    slope_deg = 0.0       # + up, - down (|slope| <= 25)
    rough_m = 0.0         # bumps of +- rough_m (a heightfield)

    [[segment.push]]      # velocity kicks, the same for every controller
    at_s = 2.0            # s after the segment's nominal start
    direction = "+y"      # +x, -x, +y, -y (world frame)
    dv_mps = 0.5

**Where a segment is.** Every segment has a nominal length: ``length_m``, or ``duration_s x
speed_mps``. Its ground lies on the x axis from the sum of the lengths before it (measured
horizontally from where the course starts, a little ahead of the robot's start: see
:data:`LEAD_IN_M`), so the terrain is fixed before any controller runs.

**When a segment is on.** A segment given by ``duration_s`` is commanded on the clock
(from the sum of the durations before it); one given by ``length_m`` on the odometer (while
the torso is over its ground). A course mixing the two is on the clock until its first
length segment and on the odometer after it. ``--command "0:0.15,20:0.7"`` is the flat
course of duration segments it names.

**Its end.** The course ends when the torso passes the end of its last segment's ground
(a length segment) or at the end of its last duration (a duration segment). A controller
that has not reached the end by the run's time limit (:meth:`Course.time_limit_s`) did not
complete the course.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.validation import check_table, excerpt

LEAD_IN_M = 0.6
"""Flat ground (the first segment's friction) between the robot's start and the course."""

RUN_OUT_M = 6.0
"""Flat ground (the last segment's friction) after the course's end."""

MAX_SLOPE_DEG = 25.0
MAX_ROUGH_M = 0.1
FRICTION_RANGE = (0.05, 2.0)
MAX_SEGMENTS = 50
MAX_COURSE_S = 600.0
MAX_SPEED_MPS = 3.0
DIRECTIONS = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0)}
SEGMENT_KEYS = ("duration_s", "length_m", "speed_mps", "friction", "slope_deg", "rough_m", "push")
PUSH_KEYS = ("at_s", "direction", "dv_mps")
TOP_KEYS = ("name", "description", "segment")


class CourseError(CpgMjError, ValueError):
    """A course file or a course that cannot be run."""


def _num(d: dict, key: str, where: str, lo: float, hi: float, default=None, lo_open=False) -> float | None:
    if key not in d:
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CourseError(f"{where}: {key} must be a number, got {excerpt(v)}")
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise CourseError(f"{where}: {key} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v:g}")
    return float(v)


@dataclasses.dataclass(frozen=True)
class Push:
    """A velocity kick of the torso, ``at_s`` after its segment's nominal start."""

    at_s: float
    direction: str
    dv_mps: float

    @property
    def dv(self) -> np.ndarray:
        return self.dv_mps * np.array(DIRECTIONS[self.direction])


@dataclasses.dataclass(frozen=True)
class Segment:
    """One segment of a course (see the module docstring)."""

    speed_mps: float
    duration_s: float | None = None
    length_m: float | None = None
    friction: float | None = None
    slope_deg: float = 0.0
    rough_m: float = 0.0
    pushes: tuple[Push, ...] = ()

    @property
    def length(self) -> float:
        """Nominal horizontal length, m."""
        return self.length_m if self.length_m is not None else self.duration_s * self.speed_mps

    @property
    def duration(self) -> float:
        """Nominal duration, s (length over speed for a length segment)."""
        return self.duration_s if self.duration_s is not None else self.length_m / self.speed_mps

    @property
    def flat(self) -> bool:
        return self.slope_deg == 0 and self.rough_m == 0

    def ground_text(self) -> str:
        parts = []
        if self.slope_deg:
            parts.append(f"{'up' if self.slope_deg > 0 else 'down'} {abs(self.slope_deg):g} deg")
        if self.friction is not None:
            parts.append(f"mu {self.friction:g}")
        if self.rough_m:
            parts.append(f"rough {self.rough_m * 100:g} cm")
        return ", ".join(parts) or "flat"


@dataclasses.dataclass(frozen=True)
class Course:
    """A course: its segments, and where and when each is (see the module docstring)."""

    name: str
    segments: tuple[Segment, ...]
    description: str = ""

    def __post_init__(self):
        if not self.segments:
            raise CourseError(f"course {self.name}: no segments")
        if len(self.segments) > MAX_SEGMENTS:
            raise CourseError(f"course {self.name}: at most {MAX_SEGMENTS} segments, got {len(self.segments)}")
        if self.nominal_s > MAX_COURSE_S:
            raise CourseError(f"course {self.name}: {self.nominal_s:.0f} s at its commanded speeds, "
                              f"at most {MAX_COURSE_S:g} s")

    @property
    def starts_m(self) -> np.ndarray:
        """Where each segment's ground starts, m from the course's start (horizontal)."""
        return np.concatenate([[0.0], np.cumsum([s.length for s in self.segments])[:-1]])

    @property
    def length_m(self) -> float:
        return float(sum(s.length for s in self.segments))

    @property
    def starts_s(self) -> np.ndarray:
        """Each segment's nominal start time, s."""
        return np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])[:-1]])

    @property
    def nominal_s(self) -> float:
        return float(sum(s.duration for s in self.segments))

    @property
    def by_clock(self) -> np.ndarray:
        """True for the segments commanded on the clock (those before the first length segment)."""
        out = np.zeros(len(self.segments), dtype=bool)
        for j, s in enumerate(self.segments):
            if s.duration_s is None:
                break
            out[j] = True
        return out

    def time_limit_s(self) -> float:
        """The run's length: the nominal time plus half of it for the odometer part, + 2 s."""
        clock = self.by_clock
        odo = sum(s.duration for s, c in zip(self.segments, clock) if not c)
        return float(self.nominal_s + 0.5 * odo + 2.0)

    def segment_at(self, t, x) -> np.ndarray:
        """The segment commanded at times ``t`` (s) with the torso at ``x`` (m from the
        course's start): the clock's while on the clock, else the ground's under the torso."""
        t, x = np.broadcast_arrays(np.asarray(t, dtype=float), np.asarray(x, dtype=float))
        n = len(self.segments)
        clock = self.by_clock
        n_clock = int(clock.sum())
        by_t = np.clip(np.searchsorted(self.starts_s, t, side="right") - 1, 0, n - 1)
        by_x = np.clip(np.searchsorted(self.starts_m, x, side="right") - 1, 0, n - 1)
        if n_clock == n:
            return by_t
        if n_clock == 0:
            return by_x
        t_odo = float(self.starts_s[n_clock])  # the clock part ends here
        return np.where(t < t_odo, np.minimum(by_t, n_clock - 1), np.maximum(by_x, n_clock))

    def ground_at(self, x) -> np.ndarray:
        """The segment whose ground lies under ``x`` (m from the course's start; the lead-in
        is the first segment's, the run-out the last one's)."""
        return np.clip(np.searchsorted(self.starts_m, np.asarray(x, dtype=float), side="right") - 1, 0,
                       len(self.segments) - 1)

    def finished(self, t, x) -> np.ndarray:
        """True once the course is over: past its last duration (clock course) or its end."""
        t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
        if self.by_clock[-1]:
            return t >= self.nominal_s
        return x >= self.length_m

    def kicks(self) -> list[tuple[float, np.ndarray]]:
        """Every push: ``(time s, dv (3,) m/s)``, in time order."""
        out = [(float(t0 + p.at_s), p.dv) for s, t0 in zip(self.segments, self.starts_s) for p in s.pushes]
        return sorted(out, key=lambda kv: kv[0])

    def command_text(self) -> str:
        return ", ".join(f"{s.length:.1f} m at {s.speed_mps:g} m/s ({s.ground_text()})" for s in self.segments)

    def as_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "length_m": self.length_m,
                "nominal_s": self.nominal_s, "time_limit_s": self.time_limit_s(),
                "segments": [{**{k: v for k, v in dataclasses.asdict(s).items() if k != "pushes"},
                              "pushes": [dataclasses.asdict(p) for p in s.pushes],
                              "start_m": float(x0), "nominal_start_s": float(t0), "by_clock": bool(c)}
                             for s, x0, t0, c in zip(self.segments, self.starts_m, self.starts_s, self.by_clock)]}


def _segment(d, i: int, where: str) -> Segment:
    w = f"{where}: segment {i + 1}"
    check_table(d, w, SEGMENT_KEYS, CourseError)
    if ("duration_s" in d) == ("length_m" in d):
        raise CourseError(f"{w}: give exactly one of duration_s and length_m")
    if "speed_mps" not in d:
        raise CourseError(f"{w}: speed_mps is required")
    speed = _num(d, "speed_mps", w, 0.0, MAX_SPEED_MPS, lo_open=True)
    pushes = d.get("push", [])
    if isinstance(pushes, dict):
        pushes = [pushes]
    if not isinstance(pushes, list):
        raise CourseError(f"{w}: push must be a list of tables")
    out = []
    for j, p in enumerate(pushes):
        pw = f"{w}: push {j + 1}"
        check_table(p, pw, PUSH_KEYS, CourseError)
        if any(k not in p for k in PUSH_KEYS):
            raise CourseError(f"{pw}: needs {', '.join(PUSH_KEYS)}")
        if p["direction"] not in DIRECTIONS:
            raise CourseError(f"{pw}: direction must be one of {', '.join(DIRECTIONS)}, got {excerpt(p['direction'])}")
        out.append(Push(_num(p, "at_s", pw, 0.0, MAX_COURSE_S), p["direction"], _num(p, "dv_mps", pw, 0.0, 5.0)))
    seg = Segment(
        speed_mps=speed,
        duration_s=_num(d, "duration_s", w, 0.0, MAX_COURSE_S, lo_open=True),
        length_m=_num(d, "length_m", w, 0.0, 1000.0, lo_open=True),
        friction=_num(d, "friction", w, *FRICTION_RANGE),
        slope_deg=_num(d, "slope_deg", w, -MAX_SLOPE_DEG, MAX_SLOPE_DEG, default=0.0),
        rough_m=_num(d, "rough_m", w, 0.0, MAX_ROUGH_M, default=0.0),
        pushes=tuple(out),
    )
    if seg.length < 0.05:
        raise CourseError(f"{w}: {seg.length:.3f} m long, at least 0.05 m")
    for p in seg.pushes:
        if p.at_s >= seg.duration:
            raise CourseError(f"{w}: a push at {p.at_s:g} s is after the segment's nominal end "
                              f"({seg.duration:.2f} s)")
    return seg


def course_from_dict(doc: dict, where: str, name: str = "") -> Course:
    """A course from a parsed TOML document (strict: unknown keys and bad values refused)."""
    check_table(doc, where, TOP_KEYS, CourseError)
    segs = doc.get("segment")
    if not isinstance(segs, list) or not segs:
        raise CourseError(f"{where}: no [[segment]] tables")
    for k in ("name", "description"):
        if k in doc and not isinstance(doc[k], str):
            raise CourseError(f"{where}: {k} must be text, got {excerpt(doc[k])}")
    if len(segs) > MAX_SEGMENTS:
        raise CourseError(f"{where}: at most {MAX_SEGMENTS} segments, got {len(segs)}")
    return Course(doc.get("name", name) or name, tuple(_segment(s, i, where) for i, s in enumerate(segs)),
                  doc.get("description", ""))


def read_course(path) -> Course:
    """Read a course file (see the module docstring).

    Raises:
        CourseError: unreadable, not TOML, unknown keys, bad values (one line).
    """
    p = Path(path)
    doc = io.read_toml(p, f"course file {p}", CourseError)
    return course_from_dict(doc, f"course file {p}", p.stem)


def command_course(times, speeds, seconds: float) -> Course:
    """The flat course of a speed command: speed ``speeds[j]`` from ``times[j]`` s, until ``seconds``."""
    ends = list(times[1:]) + [seconds]
    segs = tuple(Segment(speed_mps=float(v), duration_s=float(b - a)) for a, b, v in zip(times, ends, speeds))
    if any(v <= 0 for v in speeds):
        raise CourseError("a course's commanded speeds must be > 0 m/s")
    return Course("command " + ",".join(f"{t:g}:{v:g}" for t, v in zip(times, speeds)), segs)


SHIPPED = Path(__file__).resolve().parent.parent / "data" / "courses"
"""The courses that ship with the package: ``speed-step.toml``, ``climb.toml``, ``gentle-climb.toml``."""


def course_path(name_or_path: str) -> Path:
    """A shipped course by name (``climb``) or a file path."""
    p = Path(name_or_path)
    if p.suffix != ".toml" and (SHIPPED / f"{name_or_path}.toml").is_file():
        return SHIPPED / f"{name_or_path}.toml"
    if not p.is_file():
        shipped = ", ".join(sorted(q.stem for q in SHIPPED.glob("*.toml")))
        raise CourseError(f"no course file {p} (shipped courses: {shipped})")
    return p
