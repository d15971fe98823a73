"""Designer constraints on transition matrices (paper, section 4 and Table 2).

A constraint maps a stack of candidate matrices ``C`` (integer array ``(M, n, 2)``,
``C[m, i] = (c_{i+1,1}, c_{i+1,2})``) to a boolean mask ``(M,)``. Constraints compose with
``&`` (:class:`AllOf`); :func:`enumerate_modes` applies them to all ``3^(2n)`` matrices at
once. CPG indices are 1-based, as in the paper.

The paper's four constraints (:data:`PAPER_CONSTRAINTS`):

1. ``c11 = 1`` and ``c12 = 0``  (:class:`Fixed`)
2. ``sum_i c_i1 = 0`` and ``sum_i c_i2 = 0``  (:class:`SumZero`)
3. ``c_i1 + c_i2 = +-1`` for i = 2, 3, 4  (:class:`SingleTarget`)
4. ``X_2 != X_4`` and ``c31 != 1``  (:class:`DistinctTargets` & :class:`Linear`)

A designer writes their own in a TOML file read by :func:`load_constraints` (see
``cpg_mj/data/paper_constraints.toml``): each ``[[constraint]]`` has a ``kind`` (``fixed``,
``sum_zero``, ``single_target``, ``distinct_targets``, ``linear``, ``all``) and the fields
of that kind. ``linear`` takes an expression such as ``"c21 + c22 in [1, -1]"`` or
``"c31 != 1"`` over the coefficients ``cIJ``.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from cpg_mj.network.modes import NAMED_MODES, TransitionMatrix, name_for
from cpg_mj.util import io
from cpg_mj.util.errors import ConstraintError

MAX_N = 8
"""Largest n enumerated (3^16 = 43 million candidates, checked in chunks); larger is refused."""


class Constraint:
    """Base class: a named predicate over stacks of transition matrices."""

    name: str = ""

    def mask(self, C: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def __and__(self, other: "Constraint") -> "AllOf":
        return AllOf((self, other))

    def __call__(self, m: TransitionMatrix) -> bool:
        """Whether one matrix satisfies the constraint."""
        return bool(self.mask(np.asarray(m.c, dtype=np.int8)[None])[0])

    def _check_cpg(self, C: np.ndarray, i: int) -> None:
        if not 1 <= i <= C.shape[1]:
            raise ConstraintError(
                f"{self.name or type(self).__name__}: CPG {i} does not exist (n = {C.shape[1]})"
            )


def _is_int(value) -> bool:
    """An integer but not a bool (TOML's ``true`` would otherwise count as 1)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _cpg_index(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConstraintError(f"{what} must be a CPG index >= 1, got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class Fixed(Constraint):
    """CPG ``cpg`` has exactly the coefficients ``c`` (constraint 1: ``c1 = (1, 0)``)."""

    cpg: int
    c: tuple[int, int]
    name: str = ""

    def __post_init__(self):
        _cpg_index(self.cpg, "fixed: cpg")
        if len(self.c) != 2 or any(not _is_int(v) or v not in (-1, 0, 1) for v in self.c):
            raise ConstraintError(f"fixed: c must be two of -1, 0, 1, got {self.c!r}")

    def mask(self, C):
        self._check_cpg(C, self.cpg)
        row = C[:, self.cpg - 1]
        return (row[:, 0] == self.c[0]) & (row[:, 1] == self.c[1])

    def describe(self):
        i = self.cpg
        return f"c{i}1 = {self.c[0]} and c{i}2 = {self.c[1]}"


@dataclasses.dataclass(frozen=True)
class SumZero(Constraint):
    """``sum_i c_ij = 0`` for each column j in ``columns`` (constraint 2)."""

    columns: tuple[int, ...] = (1, 2)
    name: str = ""

    def __post_init__(self):
        if not self.columns or any(not _is_int(j) or j not in (1, 2) for j in self.columns):
            raise ConstraintError(f"sum_zero: columns must be 1 and/or 2, got {self.columns!r}")

    def mask(self, C):
        ok = np.ones(C.shape[0], dtype=bool)
        for j in self.columns:
            ok &= C[:, :, j - 1].sum(axis=1) == 0
        return ok

    def describe(self):
        return " and ".join(f"sum c_i{j} = 0" for j in self.columns)


@dataclasses.dataclass(frozen=True)
class SingleTarget(Constraint):
    """``c_i1 + c_i2 = +-1`` for each i in ``cpgs`` (constraint 3); ``None``: i >= 2."""

    cpgs: tuple[int, ...] | None = None
    name: str = ""

    def __post_init__(self):
        if self.cpgs is not None:
            if not self.cpgs:
                raise ConstraintError("single_target: cpgs must not be empty (leave it out for i >= 2)")
            for i in self.cpgs:
                _cpg_index(i, "single_target: cpgs")

    def mask(self, C):
        idx = range(2, C.shape[1] + 1) if self.cpgs is None else self.cpgs
        ok = np.ones(C.shape[0], dtype=bool)
        for i in idx:
            self._check_cpg(C, i)
            s = C[:, i - 1, 0] + C[:, i - 1, 1]
            ok &= np.abs(s) == 1
        return ok

    def describe(self):
        who = "i >= 2" if self.cpgs is None else "i in " + ", ".join(map(str, self.cpgs))
        return f"c_i1 + c_i2 = 1 or -1 for {who}"


@dataclasses.dataclass(frozen=True)
class DistinctTargets(Constraint):
    """``X_a != X_b`` for each pair (a, b): the two CPGs get different targets."""

    pairs: tuple[tuple[int, int], ...]
    name: str = ""

    def __post_init__(self):
        if not self.pairs:
            raise ConstraintError("distinct_targets: pairs must not be empty")
        for p in self.pairs:
            if len(p) != 2:
                raise ConstraintError(f"distinct_targets: each pair needs two CPGs, got {p!r}")
            for i in p:
                _cpg_index(i, "distinct_targets: pairs")

    def mask(self, C):
        ok = np.ones(C.shape[0], dtype=bool)
        for a, b in self.pairs:
            self._check_cpg(C, a)
            self._check_cpg(C, b)
            ok &= np.any(C[:, a - 1] != C[:, b - 1], axis=1)
        return ok

    def describe(self):
        return " and ".join(f"X_{a} != X_{b}" for a, b in self.pairs)


_COMPARISON = re.compile(r"^(?P<lhs>[^<>=!]*?)\s*(?P<op>not\s+in|in|==|!=|<=|>=|<|>)\s*(?P<rhs>.*)$", re.S)
_TERM = re.compile(r"\s*([+-])?\s*(?:(\d+)\s*\*\s*)?c(\d)([12])\s*")


@dataclasses.dataclass(frozen=True)
class Linear(Constraint):
    """A linear condition on the coefficients, e.g. ``"c21 + c22 in [1, -1]"``.

    Grammar: ``TERM {+|- TERM} OP RHS`` where ``TERM`` is ``cIJ`` or ``K*cIJ`` (I a CPG
    index 1-9, J 1 or 2), ``OP`` one of ``== != < <= > >= in not in`` and ``RHS`` an
    integer (or, with ``in``/``not in``, a list of integers).
    """

    expr: str
    name: str = ""

    _parsed: tuple = dataclasses.field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_parsed", self._parse())

    def _parse(self):
        text = self.expr
        if not isinstance(text, str):
            raise ConstraintError(f"linear: expr must be a string, got {text!r}")
        m = _COMPARISON.match(text)
        if not m:
            raise ConstraintError(f"linear: no comparison in {text!r} (use == != < <= > >= in)")
        lhs, op, rhs = m.group("lhs").strip(), re.sub(r"\s+", " ", m.group("op")), m.group("rhs").strip()
        terms, pos = [], 0
        while pos < len(lhs):
            t = _TERM.match(lhs, pos)
            if not t or (terms and not t.group(1)):
                raise ConstraintError(f"linear: cannot read {lhs[pos:]!r} in {text!r}")
            sign = -1 if t.group(1) == "-" else 1
            terms.append((sign * int(t.group(2) or 1), int(t.group(3)), int(t.group(4))))
            pos = t.end()
        if not terms:
            raise ConstraintError(f"linear: no coefficient cIJ on the left of {text!r}")
        try:
            if op in ("in", "not in"):
                if not (rhs.startswith("[") and rhs.endswith("]")):
                    raise ValueError
                values = tuple(int(v) for v in rhs[1:-1].split(",") if v.strip())
                if not values:
                    raise ValueError
            else:
                values = (int(rhs),)
        except ValueError:
            raise ConstraintError(
                f"linear: right-hand side of {text!r} must be an integer (a list after 'in')"
            ) from None
        return tuple(terms), op, values

    def mask(self, C):
        terms, op, values = self._parsed
        lhs = np.zeros(C.shape[0], dtype=np.int64)
        for coef, i, j in terms:
            self._check_cpg(C, i)
            lhs += coef * C[:, i - 1, j - 1]
        v = values[0]
        if op == "in":
            return np.isin(lhs, values)
        if op == "not in":
            return ~np.isin(lhs, values)
        return {"==": lhs == v, "!=": lhs != v, "<": lhs < v, "<=": lhs <= v, ">": lhs > v, ">=": lhs >= v}[op]

    def describe(self):
        return self.expr


@dataclasses.dataclass(frozen=True)
class AllOf(Constraint):
    """All of several constraints (``a & b``)."""

    parts: tuple[Constraint, ...]
    name: str = ""

    def mask(self, C):
        ok = np.ones(C.shape[0], dtype=bool)
        for p in self.parts:
            ok &= p.mask(C)
        return ok

    def describe(self):
        return " and ".join(f"({p.describe()})" for p in self.parts)


def _named(c: Constraint, name: str) -> Constraint:
    return dataclasses.replace(c, name=name)


CONSTRAINT_1 = Fixed(1, (1, 0), name="constraint 1")
CONSTRAINT_2 = SumZero((1, 2), name="constraint 2")
CONSTRAINT_3 = SingleTarget(None, name="constraint 3")
CONSTRAINT_4 = AllOf((DistinctTargets(((2, 4),)), Linear("c31 != 1")), name="constraint 4")
PAPER_CONSTRAINTS = (CONSTRAINT_1, CONSTRAINT_2, CONSTRAINT_3, CONSTRAINT_4)
"""Table 2 with constraint 1 of section 4, in the paper's numbering."""


def all_matrices(n: int) -> np.ndarray:
    """Every n x 2 matrix over {-1, 0, 1}: int8 array ``(3^(2n), n, 2)``.

    Ordered as base-3 numbers in the paper's flat order, ``c11`` most significant and
    digit ``-1 < 0 < 1``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConstraintError(f"n must be an integer >= 1, got {n!r}")
    if n > MAX_N:
        raise ConstraintError(f"n = {n} is too large to enumerate 3^{2 * n} matrices (max n = {MAX_N})")
    m = 2 * n
    codes = np.arange(3**m, dtype=np.int64)
    powers = 3 ** np.arange(m - 1, -1, -1, dtype=np.int64)
    digits = ((codes[:, None] // powers) % 3 - 1).astype(np.int8)
    return digits.reshape(-1, n, 2)


MAX_FOUND = 100_000
"""Most matrices :func:`enumerate_modes` returns; more means the constraints say too little."""
CHUNK = 1 << 18
"""Candidates checked at once (a few MB), so memory stays bounded for any n <= MAX_N."""

_ROW_VALUES = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=np.int8)
"""The 9 possible rows ``(c_i1, c_i2)`` in enumeration order."""


def _conjuncts(c: Constraint, n: int):
    """``(constraint, rows)`` pairs whose conjunction is ``c``; ``rows`` the 1-based CPGs
    it reads, or None when it reads all of them (used only to prune; the full constraint
    is still checked on every candidate)."""
    if isinstance(c, AllOf):
        for p in c.parts:
            yield from _conjuncts(p, n)
    elif isinstance(c, Fixed):
        yield c, {c.cpg}
    elif isinstance(c, SingleTarget):
        for i in (range(2, n + 1) if c.cpgs is None else c.cpgs):
            yield SingleTarget((i,)), {i}
    elif isinstance(c, DistinctTargets):
        for pair in c.pairs:
            yield DistinctTargets((pair,)), set(pair)
    elif isinstance(c, Linear):
        yield c, {i for _, i, _ in c._parsed[0]}
    else:
        yield c, None


def _row_options(n: int, constraints: Sequence[Constraint]) -> list[np.ndarray]:
    """Per CPG, the rows (of the 9) that its single-row constraints allow, in order."""
    opts = [np.ones(9, dtype=bool) for _ in range(n)]
    for c in constraints:
        for part, rows in _conjuncts(c, n):
            if rows is None or len(rows) != 1:
                continue
            (i,) = rows
            if not 1 <= i <= n:
                part.mask(np.zeros((1, n, 2), dtype=np.int8))  # raises: CPG i does not exist
            C = np.zeros((9, n, 2), dtype=np.int8)
            C[:, i - 1] = _ROW_VALUES
            opts[i - 1] &= part.mask(C)
    return [np.flatnonzero(o) for o in opts]


def iter_candidates(n: int, constraints: Sequence[Constraint] = (), chunk: int = CHUNK):
    """Chunks ``(M, n, 2)`` of the candidate matrices, in :func:`all_matrices` order.

    Rows that a single-row constraint (``fixed``, ``single_target``, a ``linear`` over
    one CPG) refuses are never generated; the others are expanded ``chunk`` at a time,
    so memory stays bounded whatever n.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConstraintError(f"n must be an integer >= 1, got {n!r}")
    if n > MAX_N:
        raise ConstraintError(f"n = {n} is too large to enumerate 3^{2 * n} matrices (max n = {MAX_N})")
    opts = _row_options(n, constraints)
    sizes = [len(o) for o in opts]
    total = int(np.prod(sizes, dtype=np.int64)) if all(sizes) else 0
    for start in range(0, total, chunk):
        idx = np.arange(start, min(start + chunk, total), dtype=np.int64)
        C = np.empty((idx.size, n, 2), dtype=np.int8)
        for i in range(n - 1, -1, -1):  # the last CPG varies fastest
            idx, d = np.divmod(idx, sizes[i])
            C[:, i] = _ROW_VALUES[opts[i][d]]
        yield C


def enumerate_modes(n: int = 4, constraints: Sequence[Constraint] = PAPER_CONSTRAINTS) -> list[TransitionMatrix]:
    """All transition matrices of size n that satisfy every constraint.

    The result lists the paper's named modes first, in Table 1 then Table 3 order, then
    the others in enumeration order, each named by :func:`cpg_mj.network.modes.name_for`.
    Candidates are checked in bounded chunks (:func:`iter_candidates`).

    Raises:
        ConstraintError: n out of range, a constraint naming a CPG that does not exist,
            or more than :data:`MAX_FOUND` matrices satisfying the constraints.
    """
    found = []
    for C in iter_candidates(n, constraints):
        ok = np.ones(C.shape[0], dtype=bool)
        for c in constraints:
            ok &= c.mask(C)
        found.extend(tuple(map(tuple, row)) for row in C[ok].tolist())
        if len(found) > MAX_FOUND:
            raise ConstraintError(
                f"more than {MAX_FOUND} of the 3^{2 * n} matrices satisfy the constraints; "
                f"add constraints (for example fixed or single_target) to narrow them")
    order = {m.c: i for i, m in enumerate(NAMED_MODES.values())}
    found.sort(key=lambda c: (order.get(c, len(order)),))
    return [TransitionMatrix(c, name_for(c)) for c in found]


# ------------------------------------------------------------------ constraints files
_KINDS = {
    "fixed": ({"cpg", "c"}, lambda d: Fixed(d["cpg"], tuple(d["c"]))),
    "sum_zero": ({"columns"}, lambda d: SumZero(tuple(d.get("columns", (1, 2))))),
    "single_target": ({"cpgs"}, lambda d: SingleTarget(None if "cpgs" not in d else tuple(d["cpgs"]))),
    "distinct_targets": ({"pairs"}, lambda d: DistinctTargets(tuple(tuple(p) for p in d["pairs"]))),
    "linear": ({"expr"}, lambda d: Linear(d["expr"])),
}
_REQUIRED = {"fixed": {"cpg", "c"}, "distinct_targets": {"pairs"}, "linear": {"expr"}}


def _short(v) -> str:
    return io.excerpt(v)


def _from_table(d, where: str) -> Constraint:
    if not isinstance(d, dict):
        raise ConstraintError(f"{where}: a constraint must be a table, got {_short(d)}")
    kind = d.get("kind")
    name = d.get("name", "")
    if not isinstance(name, str):
        raise ConstraintError(f"{where}: name must be a string")
    if kind == "all":
        extra = set(d) - {"kind", "name", "of"}
        if extra:
            raise ConstraintError(f"{where}: unknown field(s) {', '.join(sorted(extra))} for kind 'all'")
        parts = d.get("of")
        if not isinstance(parts, list) or not parts:
            raise ConstraintError(f"{where}: kind 'all' needs a non-empty list 'of'")
        return AllOf(tuple(_from_table(p, f"{where}.of[{i}]") for i, p in enumerate(parts)), name=name)
    if kind not in _KINDS:
        kinds = ", ".join([*_KINDS, "all"])
        raise ConstraintError(f"{where}: unknown kind {_short(kind)} (use one of {kinds})")
    allowed, build = _KINDS[kind]
    extra = set(d) - allowed - {"kind", "name"}
    if extra:
        raise ConstraintError(f"{where}: unknown field(s) {', '.join(sorted(extra))} for kind {kind!r}")
    missing = _REQUIRED.get(kind, set()) - set(d)
    if missing:
        raise ConstraintError(f"{where}: kind {kind!r} needs {', '.join(sorted(missing))}")
    try:
        c = build(d)
    except ConstraintError as e:
        raise ConstraintError(f"{where}: {e}") from None
    except (TypeError, ValueError, KeyError):
        raise ConstraintError(f"{where}: malformed fields for kind {kind!r}: {_short(d)}") from None
    return _named(c, name)


def load_constraints(path: str | Path) -> tuple[int, tuple[Constraint, ...]]:
    """Read a constraints file: returns ``(n, constraints)``.

    The file is TOML with an integer ``n`` (default 4) and a list ``[[constraint]]``.

    Raises:
        ConstraintError: the file is missing, not TOML, or an entry is malformed (the
            message names the file and the entry).
    """
    path = Path(path)
    data = io.read_toml(path, f"{path}: cannot read constraints file", ConstraintError)
    try:
        return _parse_file(path, data)
    except ConstraintError as e:
        raise ConstraintError(io.shorten(e, 400)) from None


def _parse_file(path: Path, data: dict) -> tuple[int, tuple[Constraint, ...]]:
    extra = set(data) - {"n", "constraint"}
    if extra:
        raise ConstraintError(f"{path}: unknown top-level key(s) {', '.join(sorted(extra))}")
    n = data.get("n", 4)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_N:
        raise ConstraintError(f"{path}: n must be an integer from 1 to {MAX_N}, got {_short(n)}")
    entries = data.get("constraint", [])
    if not isinstance(entries, list):
        raise ConstraintError(f"{path}: 'constraint' must be an array of tables ([[constraint]])")
    cons, labels = [], []
    for i, d in enumerate(entries):
        name = d.get("name") if isinstance(d, dict) else None
        label = name if isinstance(name, str) and name else f"constraint[{i}]"
        cons.append(_from_table(d, f"{path}: {label}"))
        labels.append(label)
    C = np.zeros((1, n, 2), dtype=np.int8)
    for c, label in zip(cons, labels):
        try:
            c.mask(C)
        except ConstraintError as e:
            raise ConstraintError(f"{path}: {label}: {e}") from None
    return n, tuple(cons)


PAPER_CONSTRAINTS_FILE = Path(__file__).resolve().parent.parent / "data" / "paper_constraints.toml"
