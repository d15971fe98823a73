"""Relock after a switch: cycle-by-cycle phase errors and the 3-cycle median rule.

:func:`footfall_error_series` (physics: the recorded footfalls) and :func:`error_series`
(the network's outputs) give one event per cycle from the switch on; :func:`relock_from_series`
is the first cycle after which the trailing 3-cycle median error stays within a band up to
the end; :func:`steady_bands` are each mode's own bands from its control runs.
"""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.metrics.footfalls import footfall_lag_series
from cpg_mj.network import phase
from cpg_mj.studies.transitions_config import LOCK_TOL_CYCLES


def error_series(signals: np.ndarray, t0: float, dt: float, switch_t: float, intended,
                 period_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Cycle-by-cycle phase error after ``switch_t``: ``(cycles since the switch, error)``.

    Args:
        signals: (T, n) oscillating signals (hip angles or network outputs) around 0,
            column 0 the reference (LF).
        t0: time of sample 0 (s); samples are ``dt`` apart.
        switch_t: the switch time (s).
        intended: the new mode's intended lags behind column 0 (cycles).
        period_s: the gait period (s).

    Returns:
        One event per upward zero crossing of column 0
        (:func:`cpg_mj.network.phase.lag_series`) from the switch on, the last cycle left
        out (a leg may not have crossed yet), each with the largest circular error of a
        leg's lag against ``intended``; ``None`` for a non-finite signal.
    """
    s = np.asarray(signals, dtype=float)
    if not np.all(np.isfinite(s)):
        return None
    times, lags = phase.lag_series(s, dt)
    times = times + t0
    end = t0 + (s.shape[0] - 1) * dt - period_s
    if not times.size:
        return np.empty(0), np.empty(0)
    err = phase.circular_error(lags, np.asarray(intended, float)).max(axis=1)
    sel = (times >= switch_t) & (times < end)
    return (times[sel] - switch_t) / period_s, err[sel]


def footfall_error_series(t: np.ndarray, contact: np.ndarray, dt: float, switch_t: float, intended,
                          period_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Cycle-by-cycle footfall error after ``switch_t``: ``(cycles since the switch, error)``.

    One event per main touchdown of LF (:func:`cpg_mj.metrics.footfalls.footfall_lag_series`,
    the footfalls the gait term and the footfall measures read) from the switch on, the
    last cycle left out; each with the largest circular error of a leg's touchdown lag
    against ``intended`` (``inf`` where a leg has no touchdown in that cycle); ``None`` for
    a non-finite contact signal.
    """
    c = np.asarray(contact, dtype=float)
    if not np.all(np.isfinite(c)):
        return None
    # cycles counted from the run's start, not the window's: control runs that differ only
    # in their switch time read the same footfalls
    times, lags = footfall_lag_series(t, c, period_s, dt, origin=0.0)
    if not times.size:
        return np.empty(0), np.empty(0)
    err = phase.circular_error(np.where(np.isfinite(lags), lags, 0.0), np.asarray(intended, float))
    err = np.where(np.isfinite(lags), err, np.inf).max(axis=1)
    sel = (times >= switch_t) & (times < t[-1] - period_s)
    return (times[sel] - switch_t) / period_s, err[sel]


def median3(errors: np.ndarray) -> np.ndarray:
    """The trailing 3-cycle median of an error series (from its third event on): one slow
    cycle is noise, three in a row are not."""
    e = np.asarray(errors, dtype=float)
    if e.size < 3:
        return np.empty(0)
    e = np.where(np.isfinite(e), e, np.inf)
    return np.median(np.stack([e[:-2], e[1:-1], e[2:]]), axis=0)


def relock_from_series(series, band: float) -> float | None:
    """Cycles from the switch to the first event after which the 3-cycle median error stays
    within ``band`` up to the end; ``None`` when it never does (or no series)."""
    if series is None:
        return None
    cyc, err = series
    m = median3(err)
    if m.size == 0:
        return None
    ok = m <= band
    if ok.all():
        return float(cyc[2])
    bad = np.flatnonzero(~ok)
    if bad[-1] == m.size - 1:
        return None
    return float(cyc[bad[-1] + 3])


def relock_cycles(signals: np.ndarray, t0: float, dt: float, switch_t: float, intended,
                  period_s: float, tol: float = LOCK_TOL_CYCLES) -> float | None:
    """Cycles from ``switch_t`` until every cycle's phase error stays within ``tol`` up to
    the end (:func:`cpg_mj.network.phase.relock_time` on :func:`error_series`: the measure
    of ``cpg-mj paper``'s Fig. 6 table, used for the network, whose steady error is ~0);
    ``None`` if it never does."""
    ser = error_series(signals, t0, dt, switch_t, intended, period_s)
    if ser is None:
        return None
    cyc, err = ser
    t = phase.relock_time(cyc, err, 0.0, math.inf, tol)
    return None if not math.isfinite(t) else t


def steady_bands(runs: list[dict], key: str) -> dict[tuple[str, str], list]:
    """Per (style, mode): the largest 3-cycle median error of each of its control runs
    (``key``: the run field holding the error series)."""
    out: dict[tuple[str, str], list] = {}
    for r in runs:
        if r["from"] == r["to"]:
            ser = r.get(key)
            m = median3(ser[1]) if ser is not None else np.empty(0)
            out.setdefault((r["style"], r["to"]), []).append(float(m.max()) if m.size else math.inf)
    return out
