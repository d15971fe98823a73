"""Pushes, paired across modes and separated by direction.

What a push is here: after :data:`SETTLE_S` s plus a fraction ``p / PHASES`` of a gait
cycle (``p = 0 .. PHASES - 1``, the *gait phase* of the push), the linear velocity of the
robot's free joint changes by ``dv`` in one of four directions of the world frame (``+x``
forward, ``-x`` backward, ``+y`` left, ``-y`` right). The free joint is the root of the
kinematic tree, so this is a step of the base velocity of the whole robot: every body's
velocity changes by ``dv``, the joints' relative motion is untouched, and the momentum
added is the robot's total mass times ``dv`` (reported as ``momentum_kgmps``).

Common random numbers: the push times, phases and seeds are the same for every mode (they
depend only on the phase index and the direction), so two modes' thresholds differ
because of the modes, not because of the kicks they happened to draw.

A run passes when it is upright for the whole run and the gait *resumes*: its forward
speed over the last :data:`RESUME_WINDOW_S` s is at least ``pass_speed_fraction`` of the
mode's own flat-ground speed. Per direction, ``dv`` is searched per mode (grow, then
bisect: :mod:`cpg_mj.studies.search`) for the push at which half the phases fail. Then a
logistic curve ``P(fail) = 1 / (1 + exp(-(dv - dv50) / s))`` is fitted by maximum
likelihood to every (dv, phase) outcome tried: ``dv50_mps`` is its midpoint and ``ci95``
the 2.5 and 97.5 percentiles of the midpoint refitted on :data:`BOOTSTRAP` resamples of
the phases (the spread ``s`` kept at the full fit's; ``s`` is bounded below by a tenth
of the search's resolution, so outcomes that separate perfectly give the middle of the
gap rather than no answer); the interval is widened to hold the search's final bracket,
so it is never narrower than the resolution. The *worst phase* is the one that fell at the smallest
``dv``. ``bracket`` keeps the search's own ``[last held, first failed)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.metrics.physics import planar_displacement, quat_to_rpy
from cpg_mj.studies.search import Axis, Threshold, search

SETTLE_S = 2.0
"""Time before a push, s (the network and the gait have settled)."""

PHASES = 8
"""Gait phases a push is tried at, per cycle."""

PUSH_AFTER_S = 4.0
"""How long the robot runs after the push, s."""

RESUME_WINDOW_S = 2.0
"""The gait has resumed when the speed over this last window is high enough, s."""

DIRECTIONS = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0)}
"""The four push directions (world frame; the robot starts heading +x)."""

PUSH_AXIS = Axis("dv at which half the gait phases fail", "m/s", start=0.5, limit=10.0, resolution=0.1)
"""Searched from 0.5 m/s, doubling, up to 10 m/s, to 0.1 m/s."""

BOOTSTRAP = 400
"""Bootstrap resamples of the phases for dv50's interval."""

_MU = np.linspace(0.0, PUSH_AXIS.limit, 2001)  # candidate midpoints, m/s (0.005 m/s apart)
_SPREAD = np.geomspace(PUSH_AXIS.resolution / 10, 2.0, 41)  # candidate spreads, m/s


def push_step(phase: int, control_dt: float, frequency_hz: float) -> int:
    """The control step of a push at gait phase ``phase`` (of :data:`PHASES`)."""
    cycle = 1.0 / frequency_hz
    return int(round((SETTLE_S + cycle * phase / PHASES) / control_dt))


def run_seconds(frequency_hz: float) -> float:
    """Length of a push run: settle, a cycle of push phases, then :data:`PUSH_AFTER_S`."""
    return SETTLE_S + 1.0 / frequency_hz + PUSH_AFTER_S


def resumed_speed(rec, window_s: float = RESUME_WINDOW_S) -> float:
    """Forward speed over the last ``window_s`` s, along the run's start heading (m/s)."""
    t = np.asarray(rec["t"])
    _, _, yaw = quat_to_rpy(np.asarray(rec["torso_quat"])[0])
    k = int(np.searchsorted(t, t[-1] - window_s))
    forward, _ = planar_displacement(np.asarray(rec["torso_pos"])[k:], float(yaw))
    return float(forward / max(t[-1] - t[k], 1e-9))


@dataclasses.dataclass(frozen=True)
class PushThreshold:
    """One mode's push tolerance in one direction."""

    direction: str
    dv50_mps: float
    ci95: tuple[float, float]
    worst_phase: int | None
    worst_phase_dv_mps: float | None
    momentum_kgmps: float
    threshold: Threshold
    outcomes: dict[float, tuple[bool, ...]]  # dv -> passed per phase

    def to_dict(self) -> dict:
        t = self.threshold.to_dict()
        return {"direction": self.direction, "dv50_mps": self.dv50_mps, "ci95": list(self.ci95),
                "bracket": [t["value"], t["next"]],
                "worst_phase": self.worst_phase, "worst_phase_dv_mps": self.worst_phase_dv_mps,
                "momentum_kgmps": self.momentum_kgmps, "value": t["value"], "next": t["next"], "unit": "m/s",
                "limit_held": t["limit_held"], "held": t["held"],
                "phases_passed": {repr(k): [bool(x) for x in v] for k, v in sorted(self.outcomes.items())}}


def _log_terms(mu, spread, levels):
    """``(log P(fail), log P(pass))`` of the logistic curve at each level, for every mu (and
    spread) of the grids: arrays (..., levels), computed stably."""
    z = (levels - mu) / spread
    return -np.logaddexp(0.0, -z), -np.logaddexp(0.0, z)


def fit_dv50(levels: np.ndarray, fails: np.ndarray, passes: np.ndarray) -> tuple[float, float]:
    """Maximum-likelihood ``(dv50, spread)`` of the logistic fall curve on grids, from the
    number of phases that failed and passed at each level (the middle of the maximum when
    it is flat, as under perfect separation)."""
    lf, lp = _log_terms(_MU[:, None, None], _SPREAD[None, :, None], levels[None, None, :])
    ll = (lf * fails).sum(-1) + (lp * passes).sum(-1)
    j = int(np.unravel_index(int(np.argmax(ll)), ll.shape)[1])
    top = np.flatnonzero(ll[:, j] >= ll[:, j].max() - 1e-9)
    return float(_MU[top].mean()), float(_SPREAD[j])


def summarize(direction: str, th: Threshold, outcomes: dict[float, tuple[bool, ...]], mass_kg: float,
              seed: int = 0) -> PushThreshold:
    """dv50 from the logistic fit, its bootstrap interval over phases, the worst phase (see
    the module docstring)."""
    arr = {dv: np.asarray(v, dtype=bool) for dv, v in sorted(outcomes.items())}
    levels = np.array(list(arr))
    table = np.array([arr[dv] for dv in levels]) if arr else np.zeros((0, 0), dtype=bool)  # (levels, phases)
    n = table.shape[1] if table.size else 0
    if n == 0 or table.all() or not table.any():  # nothing failed, or nothing passed: no curve to fit
        dv50, ci = (math.nan, (math.nan, math.nan)) if n == 0 or table.all() else (0.0, (0.0, 0.0))
    else:
        failed = ~table  # (levels, phases)
        dv50, spread = fit_dv50(levels, failed.sum(1), (~failed).sum(1))
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, n, (BOOTSTRAP, n))
        f = failed[:, idx].sum(-1).T  # (BOOTSTRAP, levels): failures among the resampled phases
        lf, lp = _log_terms(_MU[:, None], spread, levels[None, :])  # (mu, levels)
        ll = f @ lf.T + (n - f) @ lp.T  # (BOOTSTRAP, mu)
        best = ll.max(axis=1, keepdims=True)
        flat = ll >= best - 1e-9
        mids = (flat * _MU[None, :]).sum(1) / flat.sum(1)
        ci = (float(np.percentile(mids, 2.5)), float(np.percentile(mids, 97.5)))
        if th.next is not None and math.isfinite(th.value):  # never narrower than the search's own bracket
            ci = (min(ci[0], float(th.value)), max(ci[1], float(th.next)))
    worst, worst_dv = None, None
    for p in range(n):
        fell = [dv for dv in arr if not arr[dv][p]]
        if fell and (worst_dv is None or fell[0] < worst_dv):
            worst, worst_dv = p, float(fell[0])
    return PushThreshold(direction, float(dv50), ci, worst, worst_dv,
                         float(mass_kg * dv50) if math.isfinite(dv50) else math.nan, th,
                         {dv: tuple(bool(x) for x in v) for dv, v in arr.items()})


def search_direction(direction: str, n_modes: int, run_phases, mass_kg: float) -> list[PushThreshold]:
    """One direction's search for every mode. ``run_phases(list of (mode index, dv))``
    returns, per item, the pass/fail of each of the :data:`PHASES` phases."""
    outcomes: list[dict[float, tuple[bool, ...]]] = [{} for _ in range(n_modes)]

    def run_round(asks):
        res = run_phases(asks)
        fr = []
        for (i, dv), passed in zip(asks, res):
            outcomes[i][float(dv)] = tuple(bool(x) for x in passed)
            fr.append(float(np.mean(passed)))
        return fr

    ths = search(PUSH_AXIS, n_modes, run_round, passes=lambda frac: frac > 0.5)
    return [summarize(direction, th, outcomes[i], mass_kg) for i, th in enumerate(ths)]
