"""Mode-switch schedules: which transition matrix is active from which step (Fig. 6).

A schedule is a list of ``(step, TransitionMatrix)`` pairs, the first at step 0, steps
strictly increasing. Its text form is ``"0:bound,1500:mode4,2000:trot"``; an entry's mode
may be a literal flat matrix, ``"0:[1,0,-1,0,0,1,0,-1]"``.
"""

from __future__ import annotations

import dataclasses

from cpg_mj.network.modes import TransitionMatrix, parse_mode
from cpg_mj.util.errors import ModeError, ScheduleError
from cpg_mj.util.validation import excerpt

MAX_STEP_DIGITS = 18
"""Longest step number accepted in a schedule string (< 10^18 steps, an int64)."""


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Switching times (in steps) and the mode active from each."""

    entries: tuple[tuple[int, TransitionMatrix], ...]

    def __post_init__(self):
        if not self.entries:
            raise ScheduleError("a schedule needs at least one entry")
        if self.entries[0][0] != 0:
            raise ScheduleError(f"a schedule must start at step 0, got {self.entries[0][0]}")
        prev = -1
        for step, mode in self.entries:
            if isinstance(step, bool) or not isinstance(step, int) or step < 0:
                raise ScheduleError(f"schedule steps must be integers >= 0, got {step!r}")
            if step <= prev:
                raise ScheduleError(f"schedule steps must increase strictly, got {step} after {prev}")
            if not isinstance(mode, TransitionMatrix):
                raise ScheduleError(f"schedule entry at step {step} is not a mode")
            prev = step
        ns = {m.n for _, m in self.entries}
        if len(ns) > 1:
            raise ScheduleError(f"all modes of a schedule must have the same size, got n = {sorted(ns)}")

    @classmethod
    def constant(cls, mode: TransitionMatrix) -> "Schedule":
        """One mode from step 0 on."""
        return cls(((0, mode),))

    @property
    def n(self) -> int:
        return self.entries[0][1].n

    def mode_at(self, step: int) -> TransitionMatrix:
        """The mode active during the step from ``step`` to ``step + 1``."""
        current = self.entries[0][1]
        for s, m in self.entries:
            if s > step:
                break
            current = m
        return current

    def switch_steps(self) -> tuple[int, ...]:
        return tuple(s for s, _ in self.entries)

    def __str__(self) -> str:
        return ",".join(f"{s}:{m.name}" for s, m in self.entries)


def _split_top_level(text: str) -> list[str]:
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
            if depth < 0:
                raise ScheduleError(f"unbalanced ']' in schedule {excerpt(text)}")
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    if depth != 0:
        raise ScheduleError(f"unbalanced '[' in schedule {excerpt(text)}")
    parts.append("".join(cur))
    return parts


def parse_schedule(text: str) -> Schedule:
    """Parse ``"0:bound,1500:mode4,2000:trot"`` (modes by name or literal matrix).

    Raises:
        ScheduleError: malformed text, steps not starting at 0 or not increasing, or an
            unknown mode (the message names the entry).
    """
    if not isinstance(text, str) or not text.strip():
        raise ScheduleError("empty schedule: expected e.g. 0:bound,1500:mode4,2000:trot")
    entries = []
    for part in _split_top_level(text.strip()):
        part = part.strip()
        if ":" not in part:
            raise ScheduleError(f"schedule entry {excerpt(part)} is not STEP:MODE")
        step_txt, mode_txt = part.split(":", 1)
        step_txt = step_txt.strip()
        if not step_txt.isdigit() or not step_txt.isascii():
            raise ScheduleError(f"schedule entry {excerpt(part)}: step must be an integer >= 0")
        if len(step_txt.lstrip("0")) > MAX_STEP_DIGITS:
            raise ScheduleError(f"schedule entry {excerpt(part)}: step is too large (max {MAX_STEP_DIGITS} digits)")
        try:
            mode = parse_mode(mode_txt)
        except ModeError as e:
            raise ScheduleError(f"schedule entry {excerpt(part)}: {e}") from None
        entries.append((int(step_txt), mode))
    return Schedule(tuple(entries))
