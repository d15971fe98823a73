"""Gait fidelity from footfalls: touchdown lags, duty factors, Hildebrand's gait classes.

Hip angles say what the controller commanded; footfalls say what the body did. From a
recording's ``foot_contact`` over the metrics window:

* **Touchdowns.** Contact is first *debounced*: a loss of contact shorter than
  :data:`BOUNCE_FRACTION` of the gait period is a bounce, not a step, and is filled in
  (our walk's front feet bounce after touchdown). A touchdown is a rising edge of the
  debounced contact; per cycle (windows of one period) the touchdown that starts the
  longest contact is the foot's *main* touchdown (a foot that lands, lifts and lands
  again in one cycle counts ``touchdowns_per_cycle`` 2).
* **Touchdown lag** of leg i behind LF: for each LF touchdown ``t0`` (the period ``T``
  is the commanded one, ``1 / frequency_hz``), the first touchdown of leg i in
  ``[t0, t0 + T)`` gives ``(t_i - t0) / T``; the lags are circular means, cycles in
  [0, 1). Their circular errors against the mode's intended lags are
  ``touchdown_lag_errors``; the largest over RF, LH, RH is ``footfall_error_cycles``.
* **Hildebrand classification** (Hildebrand 1965, Science 150:701; 1976 in *Neural
  Control of Locomotion*): the *duty factor* of the hind feet (raw contact, not
  debounced) above 0.5 is *walking*, at or below 0.5 *running*; the *limb phase* is the
  fraction of the cycle by which a fore foot's touchdown follows the touchdown of the
  hind foot on the same side (``(1 - lag_LH) mod 1`` for the left pair, likewise right,
  circular mean). A gait is *symmetric* when each left-right pair is half a cycle apart
  (within 1/8); its class is then the nearest of limb phase 0 (pace), 1/4
  (lateral-sequence), 1/2 (trot), 3/4 (diagonal-sequence), quartered coarsely (Hildebrand
  subdivides further). An asymmetric gait is a *pronk* (all four together), a *bound*
  (fore pair and hind pair each together), a *half-bound* (one pair together) or a
  *gallop* (neither).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

BOUNCE_FRACTION = 0.15
"""Contact gaps shorter than this fraction of the gait period are bounces, filled in."""

PAIR_TOLERANCE = 0.125
"""Circular distance (cycles) within which two feet count as together or half apart."""

SYMMETRIC_CLASSES = ((0.0, "pace"), (0.25, "lateral-sequence"), (0.5, "trot"), (0.75, "diagonal-sequence"))


def circ_dist(a: float, b: float) -> float:
    """Circular distance of two phases in cycles, in [0, 0.5]; NaN if either is NaN."""
    d = (a - b) % 1.0
    return float(min(d, 1.0 - d))


def circ_mean(x) -> float:
    """Circular mean of phases in cycles, in [0, 1); NaN for no values."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return math.nan
    z = np.mean(np.exp(2j * np.pi * x))
    if abs(z) < 1e-12:
        return math.nan
    r = float((np.angle(z) / (2 * np.pi)) % 1.0)
    return 0.0 if r > 1.0 - 1e-9 else r


def debounce(contact: np.ndarray, min_gap: int) -> np.ndarray:
    """Contact (T, legs) bool with gaps of fewer than ``min_gap`` samples between two
    contacts filled in."""
    c = np.asarray(contact, dtype=bool).copy()
    for j in range(c.shape[1]):
        x = c[:, j]
        on = np.flatnonzero(x)
        if on.size < 2:
            continue
        gaps = np.diff(on)
        for a, g in zip(on[:-1], gaps):
            if 1 < g <= min_gap:
                x[a + 1:a + g] = True
    return c


def touchdowns(contact: np.ndarray, t: np.ndarray) -> list[np.ndarray]:
    """Touchdown times per leg: rising edges of contact (a contact at the first sample is
    not a touchdown)."""
    c = np.asarray(contact, dtype=bool)
    out = []
    for j in range(c.shape[1]):
        up = np.flatnonzero(~c[:-1, j] & c[1:, j]) + 1
        out.append(np.asarray(t)[up])
    return out


def main_touchdowns(contact: np.ndarray, t: np.ndarray, period_s: float,
                    origin: float | None = None) -> tuple[list[np.ndarray], list[float]]:
    """One touchdown per leg and gait cycle: the start of the cycle's longest contact.

    A foot may touch down more than once per cycle (our walk's front feet land, lift and
    land again); the touchdown that carries the weight is the one that starts the
    longest contact. Cycles are consecutive windows of ``period_s`` from ``origin``
    (default ``t[0]``): windows of one run cut at the same times are the same cycles.

    Returns:
        ``(touchdown times per leg, touchdowns per cycle per leg)``: the second is the
        mean number of (debounced) touchdowns per cycle, 1 for a clean step.
    """
    c = np.asarray(contact, dtype=bool)
    t = np.asarray(t)
    ncycles = max((t[-1] - t[0]) / period_s, 1e-9)
    out, per_cycle = [], []
    for j in range(c.shape[1]):
        x = np.concatenate(([False], c[:, j], [False])).astype(np.int8)
        d = np.diff(x)
        starts = np.flatnonzero(d == 1)
        ends = np.flatnonzero(d == -1)
        real = starts > 0  # a contact already on at the first sample is not a touchdown
        starts, ends = starts[real], ends[real]
        per_cycle.append(float(starts.size / ncycles))
        best: dict[int, tuple[int, float]] = {}
        for a, b in zip(starts, ends):
            k = int((t[a] - (t[0] if origin is None else origin)) // period_s)
            if k not in best or b - a > best[k][0]:
                best[k] = (b - a, float(t[a]))
        out.append(np.array(sorted(v[1] for v in best.values())))
    return out, per_cycle


def touchdown_lags(td: list[np.ndarray], period_s: float) -> tuple[float, ...]:
    """Lag of each leg's touchdown behind LF's, cycles in [0, 1) (LF itself 0); NaN for a
    leg with no touchdown within a period after an LF touchdown."""
    ref = td[0]
    lags = [0.0 if ref.size else math.nan]
    for j in range(1, len(td)):
        vals = []
        for t0 in ref:
            k = np.searchsorted(td[j], t0)
            if k < td[j].size and td[j][k] - t0 < period_s:
                vals.append((td[j][k] - t0) / period_s)
        lags.append(circ_mean(vals))
    return tuple(lags)


@dataclasses.dataclass(frozen=True)
class Footfall:
    """Footfall gait measures of one run (see the module docstring)."""

    touchdown_lags: tuple[float, ...]
    touchdown_lag_errors: tuple[float, ...]
    touchdowns_per_cycle: tuple[float, ...]
    footfall_error_cycles: float
    hind_duty_factor: float
    limb_phase: float
    walking: bool
    gait_class: str


def classify(lags, hind_duty: float) -> tuple[float, bool, str]:
    """Hildebrand's ``(limb_phase, walking, class name)`` of touchdown lags behind LF."""
    lf, rf, lh, rh = (float(x) for x in lags)
    walking = bool(hind_duty > 0.5)
    if any(math.isnan(x) for x in (rf, lh, rh)) or math.isnan(hind_duty):
        return math.nan, walking, "undetermined"
    limb = circ_mean([(lf - lh) % 1.0, (rf - rh) % 1.0])
    fore_half = circ_dist(rf, lf + 0.5) <= PAIR_TOLERANCE
    hind_half = circ_dist(rh, lh + 0.5) <= PAIR_TOLERANCE
    if fore_half and hind_half:
        name = min(SYMMETRIC_CLASSES, key=lambda c: circ_dist(limb, c[0]))[1]
        if name in ("pace", "trot"):
            return limb, walking, f"{'walking' if walking else 'running'} {name}"
        return limb, walking, f"{name} {'walk' if walking else 'run'}"
    fore_tog = circ_dist(rf, lf) <= PAIR_TOLERANCE
    hind_tog = circ_dist(rh, lh) <= PAIR_TOLERANCE
    if fore_tog and hind_tog:
        name = "pronk" if circ_dist(lh, lf) <= PAIR_TOLERANCE else "bound"
    elif fore_tog or hind_tog:
        name = "half-bound"
    else:
        name = "gallop"
    return limb, walking, name


def footfall_measures(t, foot_contact, period_s: float, intended_lags, dt: float) -> Footfall:
    """Touchdown lags and errors, hind duty factor, limb phase and gait class of a window.

    Args:
        t: window times (T,), s.
        foot_contact: window contact (T, 4), legs LF, RF, LH, RH.
        period_s: the gait period (the commanded one), s.
        intended_lags: the mode's intended lags behind LF, cycles (4,).
        dt: sample spacing, s.
    """
    c = np.asarray(foot_contact)
    if not np.all(np.isfinite(c.astype(float))) or not (math.isfinite(period_s) and period_s > 0):
        nan4 = (math.nan,) * 4
        return Footfall(nan4, nan4, nan4, math.nan, math.nan, math.nan, False, "undetermined")
    c = c != 0
    min_gap = max(1, int(round(BOUNCE_FRACTION * period_s / dt)))
    td, per_cycle = main_touchdowns(debounce(c, min_gap), np.asarray(t), period_s)
    lags = touchdown_lags(td, period_s)
    errs = tuple(circ_dist(a, b) if not math.isnan(a) else math.nan for a, b in zip(lags, intended_lags))
    worst = float(max(errs[1:])) if not any(math.isnan(e) for e in errs[1:]) else math.nan
    hind = float(np.mean(c[:, 2:]))
    limb, walking, name = classify(lags, hind)
    return Footfall(lags, errs, tuple(per_cycle), worst, hind, limb, walking, name)


def footfall_lag_series(t, foot_contact, period_s: float, dt: float,
                        origin: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cycle by cycle, the lags of the footfalls: per main touchdown ``t0`` of LF,
    ``(t_i - t0) / T mod 1`` of each leg's first main touchdown in ``[t0 - b, t0 - b + T)``
    with ``b`` a bounce's length (:data:`BOUNCE_FRACTION` of the period), NaN when it has
    none. The same debounced main touchdowns as
    :func:`footfall_measures`, so transitions, footfalls and the gait term read the same
    footfalls.

    Returns:
        ``(times of the LF touchdowns (K,), lags (K, 4))``, LF's column 0.
    """
    c = np.asarray(foot_contact) != 0
    t = np.asarray(t, dtype=float)
    if c.shape[0] < 2:
        return np.empty(0), np.empty((0, c.shape[1] if c.ndim == 2 else 4))
    min_gap = max(1, int(round(BOUNCE_FRACTION * period_s / dt)))
    td, _ = main_touchdowns(debounce(c, min_gap), t, period_s, origin)
    ref = td[0]
    lags = np.full((ref.size, len(td)), np.nan)
    lags[:, 0] = 0.0
    # the window starts a bounce's length before t0: a foot in phase with LF that lands
    # just before it (lag -0.01, i.e. 0.99) is found in this cycle, not lost to the next
    early = BOUNCE_FRACTION * period_s
    for j in range(1, len(td)):
        start = ref - early
        k = np.searchsorted(td[j], start)
        ok = k < td[j].size
        later = np.where(ok, td[j][np.minimum(k, max(td[j].size - 1, 0))] if td[j].size else np.nan, np.nan)
        within = ok & (later - start < period_s)
        lags[within, j] = np.mod((later[within] - ref[within]) / period_s, 1.0)
    return ref, lags


def intended_class(intended_lags, duty_factor: float) -> str:
    """The Hildebrand class a mode's intended lags would give at a given duty factor."""
    return classify(intended_lags, duty_factor)[2]
