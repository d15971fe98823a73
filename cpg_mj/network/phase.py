"""Phase, period and amplitude measurement of oscillating signals.

Used both on the network's outputs x_i (Fig. 4, Fig. 6) and on hip angles measured in
physics. Events are upward crossings of a signal's mid-level, located by linear
interpolation between samples. The *lag* of signal i behind a reference is the time from
each reference crossing to the next crossing of i, divided by the reference period, in
cycles in [0, 1); errors against an intended lag are circular distances in [0, 0.5].
"""

from __future__ import annotations

import dataclasses

import numpy as np


def upward_crossings(y: np.ndarray, dt: float, level: float | None = None) -> np.ndarray:
    """Times of the upward crossings of ``level`` (default: the signal's mid-range).

    Args:
        y: samples, shape (T,).
        dt: sample spacing.
        level: the crossing level; ``None`` uses ``(max + min) / 2``.

    Returns:
        Crossing times in the units of ``dt``, measured from sample 0, increasing.
    """
    y = np.asarray(y, dtype=float)
    if level is None:
        level = 0.5 * (np.max(y) + np.min(y)) if y.size else 0.0
    z = y - level
    idx = np.nonzero((z[:-1] < 0) & (z[1:] >= 0))[0]
    frac = z[idx] / (z[idx] - z[idx + 1])
    return (idx + frac) * dt


def circular_error(lag: np.ndarray, intended: np.ndarray) -> np.ndarray:
    """Circular distance between lags in cycles: values in [0, 0.5]."""
    d = np.mod(np.asarray(lag, float) - np.asarray(intended, float), 1.0)
    return np.minimum(d, 1.0 - d)


@dataclasses.dataclass(frozen=True)
class PhaseReport:
    """What :func:`measure` finds over a window of signals.

    Attributes:
        lags: lag of each signal behind signal ``ref``, cycles in [0, 1); NaN if a signal
            does not oscillate.
        periods: mean period of each signal (units of ``dt``); NaN if undefined.
        amplitudes: half the peak-to-peak range of each signal.
        cycles: number of full reference cycles the lags were averaged over.
    """

    lags: np.ndarray
    periods: np.ndarray
    amplitudes: np.ndarray
    cycles: int

    def errors(self, intended: np.ndarray) -> np.ndarray:
        """Circular error of each lag against ``intended`` (cycles, [0, 0.5])."""
        return circular_error(self.lags, intended)


def measure(signals: np.ndarray, dt: float, ref: int = 0, min_amplitude: float = 1e-6) -> PhaseReport:
    """Lags, periods and amplitudes of the columns of ``signals``.

    Args:
        signals: shape (T, n); column ``ref`` is the reference.
        dt: sample spacing.
        ref: index of the reference column.
        min_amplitude: a column whose half range is below this counts as not oscillating.

    Returns:
        A :class:`PhaseReport`. The lag of signal i is the circular mean, over the
        reference crossings that have a later crossing of i, of
        ``(t_i - t_ref) / period_ref``.
    """
    s = np.asarray(signals, dtype=float)
    if s.ndim != 2:
        raise ValueError(f"signals must be (T, n), got shape {s.shape}")
    n = s.shape[1]
    amps = 0.5 * (s.max(axis=0) - s.min(axis=0)) if s.shape[0] else np.zeros(n)
    crossings = [
        upward_crossings(s[:, j], dt) if amps[j] > min_amplitude else np.empty(0) for j in range(n)
    ]
    periods = np.array([np.mean(np.diff(c)) if c.size >= 2 else np.nan for c in crossings])
    lags = np.full(n, np.nan)
    cr = crossings[ref]
    p_ref = periods[ref]
    cycles = max(cr.size - 1, 0)
    if cr.size >= 2 and np.isfinite(p_ref):
        for j in range(n):
            cj = crossings[j]
            if cj.size == 0:
                continue
            k = np.searchsorted(cj, cr, side="left")
            ok = k < cj.size
            if not np.any(ok):
                continue
            frac = (cj[k[ok]] - cr[ok]) / p_ref
            ang = 2 * np.pi * frac
            mean = np.arctan2(np.mean(np.sin(ang)), np.mean(np.cos(ang)))
            lags[j] = np.mod(mean / (2 * np.pi), 1.0)
    return PhaseReport(lags=lags, periods=periods, amplitudes=amps, cycles=cycles)


def lag_series(signals: np.ndarray, dt: float, ref: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Cycle-by-cycle lags of each column behind column ``ref``.

    For every upward crossing of the reference (after the first), the lag of signal j is
    ``(t_j - t_ref) / T`` with ``t_j`` the first crossing of j at or after ``t_ref`` and
    ``T`` the reference's preceding period, wrapped to [0, 1).

    Returns:
        ``(times, lags)``: crossing times (units of ``dt``), shape (K,), and lags
        (K, n), NaN where a signal has no later crossing.
    """
    s = np.asarray(signals, dtype=float)
    n = s.shape[1]
    level = 0.0
    cr = upward_crossings(s[:, ref], dt, level)
    if cr.size < 2:
        return np.empty(0), np.empty((0, n))
    times = cr[1:]
    periods = np.diff(cr)
    lags = np.full((times.size, n), np.nan)
    for j in range(n):
        cj = upward_crossings(s[:, j], dt, level)
        if cj.size == 0:
            continue
        k = np.searchsorted(cj, times, side="left")
        ok = k < cj.size
        lags[ok, j] = np.mod((cj[k[ok]] - times[ok]) / periods[ok], 1.0)
    return times, lags


def relock_time(
    times: np.ndarray, errors: np.ndarray, start: float, end: float, tol: float = 0.05
) -> float:
    """Time from ``start`` until the error stays within ``tol`` up to ``end``.

    Args:
        times: event times of a :func:`lag_series` (K,).
        errors: their maximum errors over the signals of interest (K,).
        start, end: the window (a mode switch and the next one).
        tol: lock tolerance in cycles.

    Returns:
        Seconds (units of ``times``) from ``start`` to the first event after which every
        event in the window is within ``tol``; ``inf`` if the window ends unlocked or
        holds no event.
    """
    sel = (times >= start) & (times < end)
    t, e = times[sel], errors[sel]
    if t.size == 0:
        return float("inf")
    bad = np.nonzero(~(e <= tol))[0]
    if bad.size == 0:
        return float(t[0] - start)
    if bad[-1] == t.size - 1:
        return float("inf")
    return float(t[bad[-1] + 1] - start)
