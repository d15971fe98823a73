"""Transition matrices: the target-selector coefficients of eq. (5) and (7).

A mode of the network is the n x 2 matrix of coefficients ``c[i] = (c_i1, c_i2)`` that
selects the target of CPG_i, ``X_i = c_i1 x_R + c_i2 tau dx_R/dt`` (eq. 5). The paper
writes it flat, in the order ``[c11, c12, c21, c22, ...]`` (eq. 7); so does this module.

Leg order (paper, section 2.3): CPG1 -> LF, CPG2 -> RF, CPG3 -> LH, CPG4 -> RH.

Phase convention. On the limit cycle ``x_R ~ 2A cos(theta)`` and
``tau dx_R/dt ~ 2A cos(theta + pi/2)``, so each target lags ``x_R`` by a quarter-cycle
multiple: ``x_R`` by 0, ``-tau dx_R`` by 1/4, ``-x_R`` by 1/2 and ``tau dx_R`` by 3/4 of
a cycle. The paper's walk mode (LH lags LF by 3pi/2, RH by pi/2) fixes this convention.
A mode's *intended lags* are those of each CPG's target behind CPG1's target, in cycles
in [0, 1).
"""

from __future__ import annotations

import ast
import dataclasses
from typing import Iterable, Sequence

import numpy as np

from cpg_mj.util.errors import ModeError
from cpg_mj.util.validation import excerpt

LEGS = ("LF", "RF", "LH", "RH")
"""Leg driven by CPG1..CPG4 (paper, section 2.3)."""

# Lag behind x_R, in cycles, of each non-zero target, keyed by (c_i1, c_i2).
_TARGET_LAG = {(1, 0): 0.0, (0, -1): 0.25, (-1, 0): 0.5, (0, 1): 0.75}
_TARGET_TEXT = {
    (1, 0): "x_R",
    (-1, 0): "-x_R",
    (0, 1): "tau dx_R",
    (0, -1): "-tau dx_R",
    (0, 0): "0",
}


@dataclasses.dataclass(frozen=True)
class TransitionMatrix:
    """The n x 2 target-selector coefficients of one mode (eq. 5, 7).

    Attributes:
        c: ``((c11, c12), (c21, c22), ...)``, each entry in {-1, 0, 1}.
        name: the paper's name (Table 1 or 3) or a generated one.
    """

    c: tuple[tuple[int, int], ...]
    name: str = ""

    def __post_init__(self):
        rows = tuple(tuple(int(v) for v in row) for row in self.c)
        if len(rows) < 1 or any(len(r) != 2 for r in rows):
            raise ModeError(f"transition matrix must be n x 2, got {self.c!r}")
        for row, orig in zip(rows, self.c):
            for v, o in zip(row, orig):
                if v not in (-1, 0, 1) or v != o:
                    raise ModeError(
                        f"transition matrix coefficients must be -1, 0 or 1, got {excerpt(o)}"
                    )
        object.__setattr__(self, "c", rows)
        if not self.name:
            object.__setattr__(self, "name", generated_name(rows))

    @classmethod
    def from_flat(cls, flat: Sequence[int], name: str = "") -> "TransitionMatrix":
        """Build from the paper's flat order ``[c11, c12, c21, c22, ...]``.

        Raises:
            ModeError: ``flat`` is not a sequence, has an odd or zero length, or holds
                anything but the integers -1, 0 and 1 (bools are refused).
        """
        if isinstance(flat, (str, bytes)):
            raise ModeError(f"a flat transition matrix must be a list of integers, got {excerpt(flat)}")
        try:
            flat = list(flat)
        except TypeError:
            raise ModeError(
                f"a flat transition matrix must be a list of integers, got {excerpt(flat)}"
            ) from None
        if len(flat) == 0 or len(flat) % 2:
            raise ModeError(
                f"a flat transition matrix needs an even number 2n > 0 of entries, "
                f"got {len(flat)}"
            )
        for v in flat:
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ModeError(f"transition matrix coefficients must be integers, got {excerpt(v)}")
        return cls(tuple((flat[2 * i], flat[2 * i + 1]) for i in range(len(flat) // 2)), name)

    @property
    def n(self) -> int:
        """Number of CPGs."""
        return len(self.c)

    @property
    def flat(self) -> tuple[int, ...]:
        """Coefficients in the paper's order ``[c11, c12, c21, c22, ...]``."""
        return tuple(v for row in self.c for v in row)

    @property
    def array(self) -> np.ndarray:
        """The coefficients as an (n, 2) float array."""
        return np.asarray(self.c, dtype=float)

    @property
    def targets(self) -> tuple[str, ...]:
        """Human-readable target signal of each CPG, e.g. ``("x_R", "-x_R", ...)``."""
        return tuple(_TARGET_TEXT.get(row, f"{row[0]} x_R + {row[1]} tau dx_R") for row in self.c)

    @property
    def intended_lags(self) -> np.ndarray:
        """Lag of each CPG's target behind CPG1's, in cycles in [0, 1); NaN if undefined.

        A target that is not exactly one of ``+-x_R``, ``+-tau dx_R`` (a zero row, or
        two non-zero coefficients) has no single quarter-cycle lag and gives NaN.
        """
        lags = np.array([_TARGET_LAG.get(row, np.nan) for row in self.c])
        return np.mod(lags - lags[0], 1.0)

    def __str__(self) -> str:
        return f"{self.name} {list(self.flat)}"


def generated_name(c: Iterable[Sequence[int]]) -> str:
    """Name of a mode not in the paper: ``q`` and each CPG's target lag in quarters.

    ``x_R`` -> 0, ``-tau dx_R`` -> 1, ``-x_R`` -> 2, ``tau dx_R`` -> 3, anything else ``z``.
    The paper's walk is ``q0231``.
    """
    digits = []
    for row in c:
        lag = _TARGET_LAG.get(tuple(int(v) for v in row))
        digits.append("z" if lag is None else str(int(round(lag * 4))))
    return "q" + "".join(digits)


def _m(name: str, *rows: tuple[int, int]) -> TransitionMatrix:
    return TransitionMatrix(tuple(rows), name)


TABLE1 = {
    m.name: m
    for m in (
        _m("walk", (1, 0), (-1, 0), (0, 1), (0, -1)),
        _m("trot", (1, 0), (-1, 0), (-1, 0), (1, 0)),
        _m("bound", (1, 0), (1, 0), (-1, 0), (-1, 0)),
        _m("gallop", (1, 0), (0, -1), (0, 1), (-1, 0)),
    )
}
"""Table 1: the typical quadruped gaits."""

TABLE3 = {
    m.name: m
    for m in (
        _m("mode1", (1, 0), (-1, 0), (0, -1), (0, 1)),
        _m("mode2", (1, 0), (0, -1), (-1, 0), (0, 1)),
        _m("mode3", (1, 0), (0, 1), (-1, 0), (0, -1)),
        _m("mode4", (1, 0), (0, 1), (0, -1), (-1, 0)),
    )
}
"""Table 3: the constraint-satisfying modes other than the typical gaits."""

NAMED_MODES = {**TABLE1, **TABLE3}
"""All eight modes of the paper by name, Table 1 then Table 3."""

PAPER_MODES = tuple(NAMED_MODES.values())
"""The eight modes, in a fixed order: walk, trot, bound, gallop, mode1..mode4."""


def name_for(c: Iterable[Sequence[int]]) -> str:
    """The paper's name of a matrix if it is in Table 1 or 3, else the generated name."""
    rows = tuple(tuple(int(v) for v in row) for row in c)
    for m in NAMED_MODES.values():
        if m.c == rows:
            return m.name
    return generated_name(rows)


def parse_mode(text: str) -> TransitionMatrix:
    """A mode from its name (``walk``, ``mode4``) or a literal flat matrix.

    Literal matrices are written in the paper's flat order, e.g. ``[1,0,-1,0,0,1,0,-1]``;
    a literal that equals a named mode takes its name.

    Raises:
        ModeError: unknown name or malformed literal.
    """
    if not isinstance(text, str):
        raise ModeError(f"mode must be a name or a literal matrix, got {excerpt(text)}")
    s = text.strip()
    if s in NAMED_MODES:
        return NAMED_MODES[s]
    if s.startswith("["):
        try:
            flat = ast.literal_eval(s)
        except (ValueError, SyntaxError, MemoryError, RecursionError, TypeError):
            raise ModeError(f"malformed matrix literal {excerpt(s)}: expected e.g. [1,0,-1,0,0,1,0,-1]") from None
        if not isinstance(flat, (list, tuple)):
            raise ModeError(f"malformed matrix literal {excerpt(s)}: expected a list of integers")
        m = TransitionMatrix.from_flat(flat)
        return TransitionMatrix(m.c, name_for(m.c))
    if len(s) > 1 and s[0] == "q" and all(ch in "0123" for ch in s[1:]):
        inv = {0: (1, 0), 1: (0, -1), 2: (-1, 0), 3: (0, 1)}
        rows = tuple(inv[int(ch)] for ch in s[1:])
        return TransitionMatrix(rows, name_for(rows))
    known = ", ".join(NAMED_MODES)
    raise ModeError(f"unknown mode {excerpt(s)}: use one of {known}, qNNNN, or a literal [c11,c12,...]")
