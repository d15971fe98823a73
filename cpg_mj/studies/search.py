"""Thresholds searched until they fail: grow, then bisect, one search per mode.

A scenario's difficulty is one number ``x >= 0`` on an :class:`Axis` (a push's dv, a
slope's angle, a roughness amplitude, a payload fraction, or ``1 - mu`` for friction).
Each mode's search is its own: it starts at ``axis.start``, doubles ``x`` while the level
holds (up to ``axis.limit``, a physical sanity limit far beyond any robot here), then
bisects between the last level that held and the first that failed until they are within
``axis.resolution``. Every round asks all unfinished modes for their next level at once,
so a round is one batch of simulations, but a mode's levels depend only on its own
results: adding or removing modes never changes another mode's threshold.

The result per mode is a :class:`Threshold`: the bracket ``[value, next)`` in the axis's
own unit (the last level that held and the first that failed), every level tried with the
fraction of runs that passed, and whether the sanity limit itself held.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence


@dataclasses.dataclass(frozen=True)
class Axis:
    """A scenario's difficulty axis.

    Attributes:
        name: what the threshold is (``"largest dv"``, ``"lowest friction"``).
        unit: the unit of ``to_level`` values.
        start: first difficulty tried (> 0).
        limit: the largest difficulty ever tried (a physical sanity limit).
        resolution: the search stops when the bracket is this narrow (difficulty units).
        to_level: difficulty -> the level in the scenario's own unit (default: the same).
    """

    name: str
    unit: str
    start: float
    limit: float
    resolution: float
    to_level: Callable[[float], float] = staticmethod(lambda x: x)

    def level(self, x: float) -> float:
        return float(self.to_level(x))


@dataclasses.dataclass(frozen=True)
class Threshold:
    """A mode's threshold on one axis.

    Attributes:
        value: the level of the hardest difficulty that held (NaN when the first level
            tried failed: nothing held).
        next: the level of the easiest difficulty that failed (None only when the sanity
            limit itself held, ``limit_held``).
        held: ``{level: fraction of runs that passed}`` for every level tried.
        unit: the levels' unit.
        limit_held: the sanity limit held (the robot is beyond what this axis can test).
    """

    value: float
    next: float | None
    held: dict[float, float]
    unit: str
    limit_held: bool = False

    def to_dict(self) -> dict:
        return {"value": self.value, "next": self.next, "unit": self.unit, "limit_held": self.limit_held,
                "held": {repr(k): v for k, v in sorted(self.held.items())}}


@dataclasses.dataclass
class _State:
    held_x: float | None = None    # hardest difficulty that held
    failed_x: float | None = None  # easiest difficulty that failed
    tried: dict = dataclasses.field(default_factory=dict)  # x -> fraction passed
    done: bool = False

    def next_x(self, axis: Axis) -> float | None:
        if self.done:
            return None
        if self.failed_x is None:  # growing
            if self.held_x is None:
                return axis.start
            if self.held_x >= axis.limit:
                self.done = True
                return None
            return min(2.0 * self.held_x, axis.limit)
        lo = 0.0 if self.held_x is None else self.held_x
        if self.failed_x - lo <= axis.resolution * (1 + 1e-9):
            self.done = True
            return None
        return 0.5 * (lo + self.failed_x)


def search(axis: Axis, n_modes: int, run_round: Callable[[Sequence[tuple[int, float]]], Sequence[float]],
           passes: Callable[[float], bool] = lambda frac: frac >= 1.0) -> list[Threshold]:
    """Search every mode's threshold on ``axis``.

    Args:
        axis: the difficulty axis.
        n_modes: how many modes (indices ``0 .. n_modes - 1``).
        run_round: runs a list of ``(mode index, level)`` (one batch) and returns, for each,
            the fraction of its runs that passed.
        passes: whether a level held, from that fraction (default: every run passed).

    Returns:
        One :class:`Threshold` per mode.
    """
    states = [_State() for _ in range(n_modes)]
    while True:
        asks = [(i, x) for i, s in enumerate(states) if (x := s.next_x(axis)) is not None]
        if not asks:
            break
        fracs = run_round([(i, axis.level(x)) for i, x in asks])
        for (i, x), frac in zip(asks, fracs):
            s = states[i]
            s.tried[x] = float(frac)
            if passes(frac):
                s.held_x = x if s.held_x is None else max(s.held_x, x)
            else:
                s.failed_x = x if s.failed_x is None else min(s.failed_x, x)
    out = []
    for s in states:
        limit_held = s.failed_x is None
        out.append(Threshold(
            value=math.nan if s.held_x is None else axis.level(s.held_x),
            next=None if s.failed_x is None else axis.level(s.failed_x),
            held={axis.level(x): f for x, f in s.tried.items()}, unit=axis.unit, limit_held=limit_held))
    return out
