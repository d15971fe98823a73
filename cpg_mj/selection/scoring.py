"""Scores of the gait modes, and the selection section 5 of the paper asks for.

Tokiwa & Yamakawa, section 5: "From these 8 modes, one suitable mode should be selected
based on some evaluation criteria, e.g. energy consumption." (the paper then picks at
random). Here each criterion is a named term in [0, 1] computed from
:class:`cpg_mj.metrics.measures.Metrics`:

* ``stability = tolerance(sqrt(roll_rms^2 + pitch_rms^2)) * clip((min_up - 0.7) / 0.3)``
* ``energy = 1 / (1 + COT / COT_REF)``, 0 for an ``inf`` (not advancing) COT
* ``speed = v / (v + SPEED_REF_MPS)``, 0 if not advancing
* ``gait = clip(1 - footfall_error / GAIT_ERROR_ZERO_CYCLES, 0, 1)`` (the feet's lags, not the hips')

The total is the weighted mean ``sum_k w_k term_k / sum_k w_k`` and is 0 for a run that
fell (its terms are still reported). Over seeds, :func:`aggregate` gives per-mode means
and spreads, :func:`pareto_front` the modes no other beats on (speed, COT, stability),
and :func:`select` the mode with the best mean total, with a reason.

Any term whose input is NaN (undefined, e.g. a leg that never oscillated) is 0: the
worst value, never a number that could win by accident.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cpg_mj.metrics.measures import Metrics, json_safe
from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.selection.terms import (
    TERMS,
    terms,
)
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.io import excerpt, read_toml

# --------------------------------------------------------------------------------------
# Weights


@dataclasses.dataclass(frozen=True)
class Weights:
    """Weight of each term in the total; each a finite float >= 0, not all zero.

    Defaults (sum 1, so each reads as a share of the total):

    * ``energy = 0.35``: the paper's own example criterion ("e.g. energy
      consumption"), so the largest share.
    * ``speed = 0.25`` and ``stability = 0.25``: what a locomotion mode must deliver
      besides efficiency: getting somewhere, and a steady body. Equal, since neither is
      the paper's focus. (Falling is not traded off: a fallen run scores 0.)
    * ``gait = 0.15``: whether the body realises the mode's intended phases; smaller,
      because it checks the mode is what it claims rather than how good it is.
    """

    stability: float = 0.25
    energy: float = 0.35
    speed: float = 0.25
    gait: float = 0.15

    def __post_init__(self):
        for name in TERMS:
            v = getattr(self, name)
            object.__setattr__(self, name, _weight(v, f"Weights.{name}"))
        if all(getattr(self, k) == 0 for k in TERMS):
            raise ParameterError(
                f"Weights: all weights are zero ({', '.join(TERMS)}); at least one must be > 0"
            )
        if not math.isfinite(sum(getattr(self, k) for k in TERMS)):
            raise ParameterError(
                f"Weights: the weights are so large that their sum overflows ({self.as_dict()}); "
                "only their ratios matter, scale them down"
            )

    def as_dict(self) -> dict[str, float]:
        """``{term: weight}`` in :data:`TERMS` order."""
        return {k: getattr(self, k) for k in TERMS}

    @property
    def total(self) -> float:
        """Sum of the weights (> 0)."""
        return float(sum(self.as_dict().values()))


def _weight(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{where} must be a number, got {excerpt(v)}")
    if not math.isfinite(v):
        raise ParameterError(f"{where} must be finite, got {v!r}")
    if v < 0:
        raise ParameterError(f"{where} must be >= 0, got {v!r}")
    return float(v)


def load_weights(path: str | os.PathLike) -> Weights:
    """Weights from a TOML file of top-level ``term = number`` pairs.

    Keys are the term names (``stability``, ``energy``, ``speed``, ``gait``); a key
    left out keeps its default from :class:`Weights`. See
    ``cpg_mj/data/weights_default.toml`` (:data:`DEFAULT_WEIGHTS_PATH`).

    Raises:
        ParameterError: unreadable file, invalid TOML, unknown key, a value that is not
            a finite number >= 0, or all weights zero; one line naming file and key.
    """
    p = Path(path)
    data = read_toml(p, f"weights file {p}", ParameterError)
    values = {}
    for key, v in data.items():
        if key == "scenarios" and isinstance(v, dict):
            continue  # the overall selection's scenario weights: see load_scenario_weights
        if key not in TERMS:
            raise ParameterError(
                f"weights file {p}: unknown key {excerpt(key)} (the keys are {', '.join(TERMS)})"
            )
        values[key] = _weight(v, f"weights file {p}: key {key!r}")
    merged = {**Weights().as_dict(), **values}
    if all(v == 0 for v in merged.values()):
        raise ParameterError(
            f"weights file {p}: all weights are zero (keys {', '.join(TERMS)}); "
            f"at least one must be > 0"
        )
    try:
        return Weights(**merged)
    except ParameterError as exc:
        raise ParameterError(f"weights file {p}: {exc}") from None


def load_scenario_weights(path: str | os.PathLike) -> tuple[tuple[str, float], ...]:
    """The ``[scenarios]`` table of a weights file (``push = 2``, ...), as pairs for
    ``EvalConfig.scenario_weights``; empty when the file has none.

    Raises:
        ParameterError: unreadable file or invalid TOML (as :func:`load_weights`).
    """
    p = Path(path)
    data = read_toml(p, f"weights file {p}", ParameterError)
    table = data.get("scenarios", {})
    if not isinstance(table, dict):
        raise ParameterError(f"weights file {p}: scenarios must be a table of scenario = weight")
    return tuple((str(k), _weight(v, f"weights file {p}: scenarios.{k}")) for k, v in table.items())


# --------------------------------------------------------------------------------------
# Score of one run


@dataclasses.dataclass(frozen=True)
class Score:
    """The score of one run.

    Attributes:
        terms: ``{term: value in [0, 1]}`` in :data:`TERMS` order (reported even if the
            run fell).
        total: ``sum_k w_k terms[k] / sum_k w_k`` in [0, 1]; 0 if the run fell.
        upright: the run did not fall.
        weights: the weights used.
    """

    terms: dict[str, float]
    total: float
    upright: bool
    weights: Weights

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict."""
        return {
            "terms": dict(self.terms),
            "total": self.total,
            "upright": self.upright,
            "weights": self.weights.as_dict(),
        }


def score(metrics: Metrics, weights: Weights = Weights()) -> Score:
    """Score one run: the terms of :func:`terms` and their weighted mean.

    ``total = sum_k w_k term_k / sum_k w_k``, or 0 if ``metrics.upright`` is False.
    """
    t = terms(metrics)
    w = weights.as_dict()
    total = sum(w[k] * t[k] for k in TERMS) / weights.total if metrics.upright else 0.0
    return Score(terms=t, total=float(total), upright=bool(metrics.upright), weights=weights)


# --------------------------------------------------------------------------------------
# Aggregation over seeds


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and population std (ddof 0); std is NaN if any value is not finite."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    with np.errstate(invalid="ignore"):
        mean = float(np.mean(a))
    std = float(np.std(a)) if np.all(np.isfinite(a)) else math.nan
    return mean, std


_SKIP = {"upright", "advancing", "fell_at", "fall_reason", "walking", "gait_class"}
_NUMERIC = tuple(f.name for f in dataclasses.fields(Metrics) if f.name not in _SKIP)


@dataclasses.dataclass(frozen=True)
class ModeSummary:
    """One mode over its seeds.

    Attributes:
        mode: mode name.
        runs: the metrics of each seed.
        scores: the score of each seed (with ``weights``).
        mean: mean over seeds of every numeric metric (same names as
            :class:`Metrics`; per-leg tuples element-wise).
        std: population std (spread) of the same; NaN where a value is not finite
            (e.g. an ``inf`` COT).
        score_mean: mean over seeds of each term and of ``"total"``.
        score_std: population std of the same.
        upright: True only if every seed stayed upright.
        n_upright: number of seeds that stayed upright.
        fell_at: earliest fall time over the seeds, s, or None.
        fall_reasons: reason of each fallen seed.
        weights: the weights of ``scores``.
    """

    mode: str
    runs: tuple[Metrics, ...]
    scores: tuple[Score, ...]
    mean: dict[str, Any]
    std: dict[str, Any]
    score_mean: dict[str, float]
    score_std: dict[str, float]
    upright: bool
    n_upright: int
    fell_at: float | None
    fall_reasons: tuple[str, ...]
    weights: Weights

    @property
    def n_seeds(self) -> int:
        """Number of seeds."""
        return len(self.runs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (non-finite floats as strings, see ``Metrics.to_dict``)."""
        return json_safe(
            {
                "mode": self.mode,
                "n_seeds": self.n_seeds,
                "upright": self.upright,
                "n_upright": self.n_upright,
                "fell_at": self.fell_at,
                "fall_reasons": list(self.fall_reasons),
                "mean": self.mean,
                "std": self.std,
                "score_mean": self.score_mean,
                "score_std": self.score_std,
                "weights": self.weights.as_dict(),
                "runs": [m.to_dict() for m in self.runs],
            }
        )


def summarize(mode: str, runs: Sequence[Metrics], weights: Weights = Weights()) -> ModeSummary:
    """Summary of one mode over its seeds (see :class:`ModeSummary`).

    Raises:
        ParameterError: no runs, or an element is not a :class:`Metrics`.
    """
    runs = tuple(runs)
    if not runs:
        raise ParameterError(f"mode {mode!r}: no runs to aggregate")
    for m in runs:
        if not isinstance(m, Metrics):
            raise ParameterError(f"mode {mode!r}: runs must be Metrics, got {type(m).__name__}")
    mean: dict[str, Any] = {}
    std: dict[str, Any] = {}
    for name in _NUMERIC:
        vals = [getattr(m, name) for m in runs]
        if isinstance(vals[0], tuple):
            cols = list(zip(*vals))
            ms = [_mean_std(c) for c in cols]
            mean[name] = tuple(a for a, _ in ms)
            std[name] = tuple(b for _, b in ms)
        else:
            mean[name], std[name] = _mean_std(vals)
    scores = tuple(score(m, weights) for m in runs)
    score_mean, score_std = {}, {}
    for k in (*TERMS, "total"):
        vals = [s.total if k == "total" else s.terms[k] for s in scores]
        score_mean[k], score_std[k] = _mean_std(vals)
    falls = [m.fell_at for m in runs if not m.upright and m.fell_at is not None]
    return ModeSummary(
        mode=str(mode),
        runs=runs,
        scores=scores,
        mean=mean,
        std=std,
        score_mean=score_mean,
        score_std=score_std,
        upright=all(m.upright for m in runs),
        n_upright=sum(bool(m.upright) for m in runs),
        fell_at=min(falls) if falls else None,
        fall_reasons=tuple(m.fall_reason for m in runs if not m.upright),
        weights=weights,
    )


def aggregate(
    runs: Mapping[str, Sequence[Metrics]] | Iterable[tuple[str, Metrics]],
    weights: Weights = Weights(),
) -> tuple[ModeSummary, ...]:
    """Per-mode summaries over seeds, in the order modes first appear.

    Args:
        runs: ``{mode: [metrics of each seed]}`` or an iterable of
            ``(mode, metrics)`` pairs (several pairs per mode for several seeds).
        weights: weights of the per-seed scores.
    """
    groups: dict[str, list[Metrics]] = {}
    if isinstance(runs, Mapping):
        for mode, ms in runs.items():
            if isinstance(ms, Metrics):
                ms = [ms]
            groups.setdefault(str(mode), []).extend(ms)
    else:
        for item in runs:
            try:
                mode, m = item
            except (TypeError, ValueError):
                raise ParameterError(f"runs must be (mode, Metrics) pairs, got {item!r}") from None
            groups.setdefault(str(mode), []).append(m)
    return tuple(summarize(mode, ms, weights) for mode, ms in groups.items())


# --------------------------------------------------------------------------------------
# Pareto front and selection


def _objectives(row: ModeSummary) -> tuple[float, float, float]:
    """(forward speed, -COT, stability): larger is better in each."""
    return (row.mean["forward_speed_mps"], -row.mean["cot"], row.score_mean["stability"])


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """Weak Pareto dominance, larger better: ``a >= b`` everywhere and ``>`` somewhere."""
    return all(x >= y for x, y in zip(a, b)) and any(x > y for x, y in zip(a, b))


def pareto_front(rows: Sequence[ModeSummary]) -> tuple[str, ...]:
    """Modes that no other mode beats on forward speed (up), COT (down) and stability (up).

    Compared on the seed means: ``mean["forward_speed_mps"]``, ``mean["cot"]`` and
    ``score_mean["stability"]`` (the stability term combines roll, pitch and min
    torso_up into one number). A mode is on the front if no other candidate weakly
    dominates it (better or equal on all three, strictly better on one). Candidates are
    the modes upright in every seed with no NaN objective; fallen modes are never on
    the front and do not push others off it.

    Returns:
        Names of the front's modes, in the order of ``rows``.
    """
    cand = []
    for r in rows:
        obj = _objectives(r)
        if r.upright and not any(math.isnan(x) for x in obj):
            cand.append((r.mode, obj))
    return tuple(
        name
        for i, (name, obj) in enumerate(cand)
        if not any(dominates(o2, obj) for j, (_, o2) in enumerate(cand) if j != i)
    )


@dataclasses.dataclass(frozen=True)
class Selection:
    """The selected mode and why.

    Attributes:
        mode: the selected mode's name.
        why: a human-readable reason (terms that drove it, margin over the runner-up).
        total: its mean total score over seeds.
        runner_up: the second-ranked mode, or None if there was one mode.
        margin: ``total - runner-up total`` (0 with one mode).
        ranking: ``((mode, mean total), ...)`` best first.
        upright: the selected mode stayed upright in every seed.
    """

    mode: str
    why: str
    total: float
    runner_up: str | None
    margin: float
    ranking: tuple[tuple[str, float], ...]
    upright: bool


def _paper_order(name: str, position: int) -> tuple[int, int]:
    names = [m.name for m in PAPER_MODES]
    return (names.index(name), 0) if name in names else (len(names), position)


def select(rows: Sequence[ModeSummary], weights: Weights | None = None) -> Selection:
    """The mode with the best mean total score over its seeds.

    Each row is re-scored with ``weights`` (default ``Weights()``), so one set of runs
    can be selected under different weights. Ranking: modes upright in every seed
    first (a mode that ever falls is not one to choose, whatever its other seeds
    score), then by mean total, highest first; ties are broken by mode order: the
    paper's order (``PAPER_MODES``: walk, trot, bound, gallop, mode1..mode4), then
    other modes in the order given.

    Raises:
        ParameterError: no rows.
    """
    rows = list(rows)
    if not rows:
        raise ParameterError("select: no modes to select from")
    weights = Weights() if weights is None else weights
    if not isinstance(weights, Weights):
        raise ParameterError(f"select: weights must be Weights, got {type(weights).__name__}")
    rescored = [summarize(r.mode, r.runs, weights) for r in rows]
    order = {id(r): _paper_order(r.mode, i) for i, r in enumerate(rescored)}
    ranked = sorted(rescored, key=lambda r: (not r.upright, -r.score_mean["total"], order[id(r)]))
    best = ranked[0]
    ranking = tuple((r.mode, r.score_mean["total"]) for r in ranked)
    runner = ranked[1] if len(ranked) > 1 else None
    margin = best.score_mean["total"] - runner.score_mean["total"] if runner else 0.0
    return Selection(
        mode=best.mode,
        why=_why(best, runner, weights),
        total=best.score_mean["total"],
        runner_up=runner.mode if runner else None,
        margin=float(margin),
        ranking=ranking,
        upright=best.upright,
    )


def _effective_terms(row: ModeSummary) -> dict[str, float]:
    """Mean over seeds of each term, counting a fallen seed's terms as 0 (so the
    weighted sum of these equals the mean total)."""
    return {
        k: float(np.mean([s.terms[k] if s.upright else 0.0 for s in row.scores])) for k in TERMS
    }


def _fmt_terms(d: Mapping[str, float], digits: int = 2) -> str:
    return ", ".join(f"{k} {d[k]:.{digits}f}" for k in TERMS)


def _why(best: ModeSummary, runner: ModeSummary | None, weights: Weights) -> str:
    n = best.n_seeds
    head = (
        f"{best.mode}: mean total {best.score_mean['total']:.3f} over {n} seed"
        f"{'s' if n != 1 else ''} (terms {_fmt_terms(best.score_mean)}; "
        f"weights {_fmt_terms(weights.as_dict())})"
    )
    if not best.upright:
        head += f"; no mode stayed upright in every seed ({best.mode} fell in " \
                f"{n - best.n_upright} of {n})"
    if runner is None:
        return head + "; the only mode"
    margin = best.score_mean["total"] - runner.score_mean["total"]
    if best.upright and not runner.upright:
        k = runner.n_seeds - runner.n_upright
        return head + (
            f"; every other mode fell in some seed (runner-up {runner.mode}, total "
            f"{runner.score_mean['total']:.3f}, fell in {k} of {runner.n_seeds})"
        )
    if margin == 0:
        return head + f"; tied with {runner.mode}, chosen by mode order"
    eb, er = _effective_terms(best), _effective_terms(runner)
    w = weights.as_dict()
    contrib = {k: w[k] * (eb[k] - er[k]) / weights.total for k in TERMS}
    ahead = sorted((k for k in TERMS if contrib[k] > 0), key=lambda k: -contrib[k])
    behind = sorted((k for k in TERMS if contrib[k] < 0), key=lambda k: contrib[k])
    text = f"; {margin:.3f} ahead of {runner.mode} ({runner.score_mean['total']:.3f})"
    if ahead:
        text += ", driven by " + ", ".join(f"{k} (+{contrib[k]:.3f})" for k in ahead)
    if behind:
        text += f"; {runner.mode} is better on " + ", ".join(
            f"{k} ({contrib[k]:.3f})" for k in behind
        )
    return head + text
