"""Confidence: 95% intervals over seeds (and replicas), and selections that admit ties.

* **Interval of a mean** (:func:`t_interval`): ``mean +- t_{0.975, n-1} s / sqrt(n)``,
  Student's t with the sample standard deviation ``s`` (ddof 1). One value has no
  spread to measure: its half-width is ``inf``. Non-finite values give NaN.
* **Telling two modes apart** (:func:`difference`): the per-seed differences of their
  total scores, *paired by seed* (seed k gives both modes the same joint and network
  perturbations), and the t interval of their mean. The modes are told apart when that
  interval excludes 0.
* **The decision** (:func:`decide`): the best-ranked mode is *selected alone* only when
  every other candidate is told apart from it; otherwise the selection is a *tie*
  between the best mode and every mode not told apart from it. For each tied pair,
  :func:`seeds_to_separate` gives the smallest number of seeds at which the measured
  mean difference would exceed the interval half-width at the measured spread (``inf``
  when the measured difference is 0).

Modes that fell in some seed rank after every mode that stayed upright (the ranking rule
of :func:`cpg_mj.selection.scoring.select`), and are never in a tie with an upright best mode.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np


def _stats():
    """``scipy.stats``, imported when an interval is first asked for: it is most of the
    time ``import cpg_mj`` would otherwise take."""
    from scipy import stats

    return stats


LEVEL = 0.95
"""Confidence level of every interval."""

MAX_SEEDS_REPORTED = 100_000
"""Beyond this many seeds, :func:`seeds_to_separate` reports ``inf``."""


def t_interval(values: Sequence[float], level: float = LEVEL) -> tuple[float, float]:
    """``(mean, half_width)`` of the Student-t interval of the mean.

    ``half_width = t_{(1 + level)/2, n-1} * s / sqrt(n)``; ``inf`` for one value; NaN
    if any value is not finite or there are none.
    """
    a = np.asarray(values, dtype=float)
    if a.size == 0 or not np.all(np.isfinite(a)):
        return (float(np.mean(a)) if a.size else math.nan), math.nan
    m = float(np.mean(a))
    if a.size == 1:
        return m, math.inf
    s = float(np.std(a, ddof=1))
    return m, float(_stats().t.ppf(0.5 + level / 2, a.size - 1) * s / math.sqrt(a.size))


def seeds_to_separate(mean_diff: float, sd_diff: float, level: float = LEVEL) -> float:
    """Smallest n with ``t_{n-1} sd / sqrt(n) < |mean|`` (n >= 2): the seeds a paired
    comparison needs at this spread; ``inf`` if the mean is 0 or n would exceed
    :data:`MAX_SEEDS_REPORTED`; 2 when the spread is 0 and the mean is not."""
    if not (math.isfinite(mean_diff) and math.isfinite(sd_diff)) or mean_diff == 0:
        return math.inf
    if sd_diff == 0:
        return 2.0
    q = 0.5 + level / 2
    stats = _stats()
    # t_{n-1} > z: start from the normal approximation and step up
    n = max(2, int(math.ceil((stats.norm.ppf(q) * sd_diff / abs(mean_diff)) ** 2)))
    while n <= MAX_SEEDS_REPORTED:
        if stats.t.ppf(q, n - 1) * sd_diff / math.sqrt(n) < abs(mean_diff):
            return float(n)
        n += max(1, n // 20)
    return math.inf


@dataclasses.dataclass(frozen=True)
class Difference:
    """Paired difference of two modes' totals over seeds (``a - b``)."""

    a: str
    b: str
    mean: float
    half_width: float
    sd: float
    n: int
    separated: bool
    seeds_needed: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def difference(a: str, totals_a: Sequence[float], b: str, totals_b: Sequence[float],
               level: float = LEVEL) -> Difference:
    """The paired (by seed) difference ``a - b`` of two modes' per-seed totals."""
    d = np.asarray(totals_a, dtype=float) - np.asarray(totals_b, dtype=float)
    m, hw = t_interval(d, level)
    sd = float(np.std(d, ddof=1)) if d.size > 1 else math.nan
    sep = bool(math.isfinite(hw) and abs(m) > hw)
    need = float(d.size) if sep else (seeds_to_separate(m, sd, level) if d.size > 1 else math.inf)
    return Difference(a, b, m, hw, sd, int(d.size), sep, need)


@dataclasses.dataclass(frozen=True)
class Decision:
    """Whether the best-ranked mode beats every other beyond the interval.

    Attributes:
        best: the best-ranked mode (``Selection.mode``).
        decided: True when every other candidate is told apart from ``best``.
        tie: ``best`` and every mode not told apart from it, in ranking order (just
            ``(best,)`` when decided).
        differences: ``best - other`` for each other mode, in ranking order.
        level: the confidence level.
    """

    best: str
    decided: bool
    tie: tuple[str, ...]
    differences: tuple[Difference, ...]
    level: float = LEVEL

    def text(self) -> str:
        """One sentence for the report."""
        if self.decided:
            if not self.differences:
                return f"{self.best} is the only mode"
            d = self.differences[0]
            return (f"{self.best} beats the runner-up {d.b} beyond the {self.level:.0%} interval "
                    f"(difference {d.mean:.3f} +- {d.half_width:.3f} over {d.n} seeds)")
        others = [d for d in self.differences if d.b in self.tie]
        if others and others[0].n < 2:
            return (f"TIE: {', '.join(self.tie)} cannot be told apart: one seed measures no spread "
                    f"(best {self.best}; run at least 2 seeds, better 3 or more)")
        parts = ", ".join(
            f"{d.b} ({d.mean:+.3f} +- {'inf' if not math.isfinite(d.half_width) else f'{d.half_width:.3f}'}; "
            f"{'>' + str(MAX_SEEDS_REPORTED) if not math.isfinite(d.seeds_needed) else int(d.seeds_needed)}"
            " seeds would separate it at this spread)" for d in others)
        return (f"TIE: {', '.join(self.tie)} cannot be told apart at {self.level:.0%} "
                f"(best {self.best}; difference to {parts})")

    def to_dict(self) -> dict:
        return {"best": self.best, "decided": self.decided, "tie": list(self.tie), "level": self.level,
                "differences": [d.to_dict() for d in self.differences]}


def decide(summaries, ranking: Sequence[str], level: float = LEVEL) -> Decision:
    """The decision over per-mode summaries (:class:`cpg_mj.selection.scoring.ModeSummary`, one
    score per seed in the same seed order) ranked by ``ranking`` (best first)."""
    by = {s.mode: s for s in summaries}
    best = by[ranking[0]]
    tb = [sc.total for sc in best.scores]
    diffs, tie = [], [best.mode]
    for name in ranking[1:]:
        o = by[name]
        d = difference(best.mode, tb, name, [sc.total for sc in o.scores], level)
        if best.upright and not o.upright:
            d = dataclasses.replace(d, separated=True)
        diffs.append(d)
        if not d.separated:
            tie.append(name)
    return Decision(best.mode, len(tie) == 1, tuple(tie), tuple(diffs), level)


def row_intervals(summary, fields: Sequence[str]) -> dict[str, float]:
    """95% half-widths over seeds of metrics (by :class:`Metrics` field) and score terms
    (``"score"`` for the total)."""
    out = {}
    for f in fields:
        if f == "score":
            vals = [s.total for s in summary.scores]
        elif f in summary.scores[0].terms:
            vals = [s.terms[f] for s in summary.scores]
        else:
            vals = [getattr(m, f) for m in summary.runs]
        out[f] = t_interval(vals)[1]
    return out
