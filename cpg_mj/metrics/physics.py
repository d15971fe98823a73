"""Physical quantities read from a recording, one formula each: the fall rule, orientation,
heights, work and power, cost of transport, displacement and speed along the start heading,
Froude number, the hip-phase estimate and per-leg duty factor (the window of a run is the
samples after ``settle``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.network import phase
from cpg_mj.network.modes import LEGS
from cpg_mj.network.params import finite_number
from cpg_mj.sim.recording import PER_SAMPLE_FIELDS, as_recording
from cpg_mj.util.errors import ParameterError

G = 9.81
"""Gravitational acceleration, m/s^2 (the value the simulation uses)."""

DEFAULT_SETTLE_S = 2.0
"""Default ramp-in time excluded from the window, s."""

MIN_DISTANCE_M = 0.01
"""Forward displacement over the window at or below which a run is *not advancing*, m.

One centimetre is far below any stride of a walking robot, so a run below it has not
gone anywhere; its cost of transport is ``inf`` instead of a huge finite number that
could win a comparison by accident.
"""

MIN_SPEED_MPS = 1e-3
"""Mean forward speed over the window below which a run is *not advancing*, m/s."""

def positive_number(v, name: str) -> float:
    x = finite_number(name, v)
    if x <= 0:
        raise ParameterError(f"{name} must be > 0, got {v!r}")
    return x


def check_settle(settle) -> float:
    s = finite_number("settle", settle)
    if s < 0:
        raise ParameterError(f"settle must be >= 0 s, got {settle!r}")
    return s


def contact_float(foot_contact) -> np.ndarray:
    """Foot contact as floats: 1.0 in contact, 0.0 not, NaN where the value is not finite,
    so a duty factor over it cannot silently become a number."""
    c = np.asarray(foot_contact, dtype=float)
    return np.where(np.isfinite(c), (c != 0).astype(float), np.nan)


def window(t: np.ndarray, settle: float) -> np.ndarray:
    """Boolean mask of the window ``t >= settle`` (to within 1e-9 s of float rounding)."""
    return np.asarray(t) >= settle - 1e-9


# --------------------------------------------------------------------------------------
# Fall rule


@dataclasses.dataclass(frozen=True)
class FallRule:
    """When a torso counts as fallen; shared with the physics tests.

    The torso has fallen at the first sample where ``torso_up < min_up`` or
    ``torso_z < min_height_ratio * standing_height``, or where either value is not
    finite. ``torso_up = 0.7`` is a tilt of acos(0.7) = 45.6 deg; half the standing
    height means the body is sitting on its legs or the ground.

    Attributes:
        min_up: lowest allowed torso z-axis . world z, in [-1, 1].
        min_height_ratio: lowest allowed torso height as a fraction of the standing
            height, >= 0.
    """

    min_up: float = 0.7
    min_height_ratio: float = 0.5

    def __post_init__(self):
        for name in ("min_up", "min_height_ratio"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ParameterError(f"FallRule.{name} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ParameterError(f"FallRule.{name} must be finite, got {v}")
            object.__setattr__(self, name, float(v))
        if not -1.0 <= self.min_up <= 1.0:
            raise ParameterError(f"FallRule.min_up must be in [-1, 1], got {self.min_up}")
        if self.min_height_ratio < 0:
            raise ParameterError(
                f"FallRule.min_height_ratio must be >= 0, got {self.min_height_ratio}"
            )

    def min_height(self, standing_height: float) -> float:
        """Lowest allowed torso height, m: ``min_height_ratio * standing_height``."""
        return self.min_height_ratio * positive_number(standing_height, "standing_height")

    def fallen(self, torso_up, torso_z, standing_height: float) -> np.ndarray:
        """Element-wise: has the torso fallen at these samples (NaN counts as fallen)."""
        up = np.asarray(torso_up, dtype=float)
        z = np.asarray(torso_z, dtype=float)
        bad = ~(np.isfinite(up) & np.isfinite(z))
        with np.errstate(invalid="ignore"):
            return bad | (up < self.min_up) | (z < self.min_height(standing_height))

    def first_fall(self, t, torso_up, torso_z, standing_height: float) -> tuple[float | None, str]:
        """Time of the first fallen sample and why, or ``(None, '')`` if none fell."""
        f = self.fallen(torso_up, torso_z, standing_height)
        idx = np.flatnonzero(f)
        if idx.size == 0:
            return None, ""
        i = int(idx[0])
        ti = float(np.asarray(t)[i])
        up = float(np.asarray(torso_up)[i])
        z = float(np.asarray(torso_z)[i])
        if not (math.isfinite(up) and math.isfinite(z)):
            return ti, f"non-finite torso state at t={ti:.3f} s"
        if up < self.min_up:
            return ti, f"torso_up {up:.3f} < {self.min_up:g} at t={ti:.3f} s"
        return ti, (
            f"torso height {z:.3f} m < {self.min_height_ratio:g} x standing height "
            f"{standing_height:g} m at t={ti:.3f} s"
        )


def detect_fall(
    rec, standing_height: float, rule: FallRule = FallRule()
) -> tuple[float | None, str]:
    """When and why a run fell, over the whole run (ramp-in included).

    Three causes, the earliest wins (ties: recorded failure, then non-finite data, then
    the rule):

    * the recorded ``failure`` (reason kept verbatim, time ``failure_time``, or the last
      sample's time if ``failure_time`` is NaN);
    * the first sample where any per-sample field is not finite;
    * the first sample where ``rule`` fires.

    Returns:
        ``(fell_at, reason)`` with ``fell_at`` in s, or ``(None, '')``.
    """
    r = as_recording(rec)
    found = []
    if r.failure:
        ft = r.failure_time if math.isfinite(r.failure_time) else float(r.t[-1])
        found.append((ft, 0, r.failure))
    for key in PER_SAMPLE_FIELDS:
        a = getattr(r, key)
        bad = ~np.isfinite(a) if a.ndim == 1 else ~np.all(np.isfinite(a), axis=1)
        idx = np.flatnonzero(bad)
        if idx.size:
            ti = float(r.t[idx[0]])
            found.append((ti, 1, f"non-finite {key} at t={ti:.3f} s"))
    ti, reason = rule.first_fall(r.t, r.torso_up, r.torso_pos[:, 2], standing_height)
    if ti is not None:
        found.append((ti, 2, reason))
    if not found:
        return None, ""
    ti, _, reason = min(found, key=lambda x: (x[0], x[1]))
    return ti, reason


# --------------------------------------------------------------------------------------
# Orientation


def quat_to_rpy(quat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw (rad) of world-frame quaternions (w, x, y, z), ZYX Euler.

    ``R = Rz(yaw) Ry(pitch) Rx(roll)``; with ``R`` the body-to-world rotation,

    * roll  = atan2(R21, R22): about the body forward (x) axis,
    * pitch = asin(-R20): about the lateral axis of the current heading,
    * yaw   = atan2(R10, R00): heading of the body x axis.

    Roll and pitch do not depend on yaw, so they are the same measured about the start
    heading or the current one. Quaternions are normalised first (zero norm -> NaN).
    """
    q = np.asarray(quat, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(-2 * (x * z - w * y), -1.0, 1.0))
    yaw = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_deg(angle_deg: float) -> float:
    """An angle wrapped to (-180, 180] degrees."""
    a = -((-angle_deg + 180.0) % 360.0) + 180.0
    return float(a)


# --------------------------------------------------------------------------------------
# One function per metric


def torso_up_stats(torso_up) -> tuple[float, float]:
    """``(min, mean)`` of torso_up = torso z-axis . world z (dimensionless, 1 upright)."""
    up = np.asarray(torso_up, dtype=float)
    return float(np.min(up)), float(np.mean(up))


def roll_pitch_rms_deg(torso_quat) -> tuple[float, float]:
    """Root-mean-square roll and pitch over the samples, degrees.

    ``roll_rms = sqrt(mean(roll^2))``, likewise pitch, with roll and pitch from
    :func:`quat_to_rpy`. A constant 5 deg roll gives 5 (offsets count, not only wobble).
    """
    roll, pitch, _ = quat_to_rpy(torso_quat)
    return (
        float(np.degrees(np.sqrt(np.mean(roll**2)))),
        float(np.degrees(np.sqrt(np.mean(pitch**2)))),
    )


def height_stats(torso_z) -> tuple[float, float]:
    """``(std, max - min)`` of torso height, m (population std)."""
    z = np.asarray(torso_z, dtype=float)
    return float(np.std(z)), float(np.max(z) - np.min(z))


def work(t, power) -> float:
    """Actuator work ``E = integral of power dt``, J, by the trapezoid rule."""
    return float(np.trapezoid(np.asarray(power, dtype=float), np.asarray(t, dtype=float)))


def mean_power(work_j: float, duration_s: float) -> float:
    """Mean actuator power ``E / duration``, W."""
    return float(work_j / duration_s)


def is_advancing(distance_m: float, duration_s: float) -> bool:
    """Whether a run went forward: ``d > MIN_DISTANCE_M`` and ``d / duration >= MIN_SPEED_MPS``.

    NaN distance is not advancing.
    """
    if not (math.isfinite(distance_m) and duration_s > 0):
        return False
    return distance_m > MIN_DISTANCE_M and distance_m / duration_s >= MIN_SPEED_MPS


def cost_of_transport(work_j: float, mass_kg: float, distance_m: float, duration_s: float) -> float:
    """Dimensionless cost of transport ``COT = E / (m g d)``.

    ``E`` actuator work (J), ``m`` mass (kg), ``g`` = :data:`G`, ``d`` forward
    displacement (m). ``inf`` if the run is not advancing (:func:`is_advancing`), so
    standing still never looks cheap; NaN if ``E`` or ``d`` is NaN.
    """
    if not (math.isfinite(work_j) and math.isfinite(distance_m)):
        return math.nan
    if not is_advancing(distance_m, duration_s):
        return math.inf
    return float(work_j / (mass_kg * G * distance_m))


def planar_displacement(torso_pos, heading_rad: float) -> tuple[float, float]:
    """``(forward, lateral)`` displacement from the first to the last sample, m.

    ``forward = dp . (cos h, sin h, 0)``, ``lateral = dp . (-sin h, cos h, 0)``
    (positive to the left), with ``dp = p_end - p_start`` and ``h`` the start heading.
    NaN if any sample is not finite (a diverged run did not travel a real distance).
    """
    p = np.asarray(torso_pos, dtype=float)
    if not np.all(np.isfinite(p)):
        return math.nan, math.nan
    dp = p[-1] - p[0]
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return float(dp[0] * c + dp[1] * s), float(-dp[0] * s + dp[1] * c)


SPEED_DEFINITION = ("the torso's displacement along its heading at the start of the window, per second of the "
                    "window (a run's speed: one window after settling; a path's length: consecutive 0.5 s "
                    "windows summed; a moving speed: a centred window)")
"""The one definition of speed and distance every study uses (written into its results)."""

PATH_WINDOW_S = 0.5
"""Window of a path's length (s): long enough to average out the stride's sway."""


def headings(torso_quat) -> np.ndarray:
    """Yaw of each sample (rad)."""
    return np.asarray(quat_to_rpy(np.asarray(torso_quat, dtype=float))[2], dtype=float).reshape(-1)


def along_heading(torso_pos, torso_quat, k0, k1) -> np.ndarray:
    """Displacement from sample ``k0`` to ``k1`` along the heading at ``k0`` (arrays of
    indices), m."""
    p = np.asarray(torso_pos, dtype=float)[:, :2]
    k0, k1 = np.asarray(k0), np.asarray(k1)
    yaw = headings(np.asarray(torso_quat)[k0].reshape(-1, 4)).reshape(k0.shape)
    d = p[k1] - p[k0]
    return d[..., 0] * np.cos(yaw) + d[..., 1] * np.sin(yaw)


def path_length(torso_pos, torso_quat, dt: float, window_s: float = PATH_WINDOW_S) -> float:
    """Distance travelled: the displacements along the heading of consecutive windows of
    ``window_s`` (the last one shorter), summed, m (:data:`SPEED_DEFINITION`)."""
    n = len(np.asarray(torso_pos))
    if n < 2:
        return 0.0
    stride = max(1, int(round(window_s / dt)))
    k0 = np.arange(0, n - 1, stride)
    k1 = np.minimum(k0 + stride, n - 1)
    return float(np.sum(along_heading(torso_pos, torso_quat, k0, k1)))


def moving_speed(torso_pos, torso_quat, dt: float, window_s: float = 1.0) -> np.ndarray:
    """Speed of a centred window of ``window_s`` at each sample (NaN near the ends), m/s:
    the displacement along the heading at the window's start over its length."""
    n = len(np.asarray(torso_pos))
    h = int(round(window_s / dt / 2))
    out = np.full(n, np.nan)
    if n > 2 * h and h > 0:
        k0 = np.arange(0, n - 2 * h)
        out[h:n - h] = along_heading(torso_pos, torso_quat, k0, k0 + 2 * h) / (2 * h * dt)
    return out


def forward_speed(forward_m: float, duration_s: float) -> float:
    """Mean velocity along the start heading, ``forward displacement / duration``, m/s."""
    return float(forward_m / duration_s)


def heading_change_deg(start_yaw_rad: float, end_yaw_rad: float) -> float:
    """Yaw at the end of the window minus the start heading, degrees in (-180, 180].

    NaN if either yaw is NaN.
    """
    if not (math.isfinite(start_yaw_rad) and math.isfinite(end_yaw_rad)):
        return math.nan
    return wrap_deg(math.degrees(end_yaw_rad - start_yaw_rad))


def froude(speed_mps: float, hip_height_m: float) -> float:
    """Froude number ``Fr = v^2 / (g l)``, with ``l`` the hip height (leg length), m."""
    return float(speed_mps**2 / (G * hip_height_m))


@dataclasses.dataclass(frozen=True)
class GaitPhase:
    """Achieved leg phases from hip angles (see :func:`gait_phase`)."""

    lags: tuple[float, ...]
    errors: tuple[float, ...]
    max_error: float
    period_s: float
    cycles: int


def gait_phase(hip_angle, dt: float, intended_lags) -> GaitPhase:
    """Achieved lag of each leg behind LF, its circular error and the gait period.

    Hip angles have their mean removed and go to :func:`cpg_mj.network.phase.measure` with LF
    as reference: ``lag_i`` is the time from each LF upward mid-level crossing to the
    next crossing of leg i over the LF period, circular-mean, cycles in [0, 1).
    ``error_i = min(|lag_i - intended_i| mod 1, 1 - ...)`` in [0, 0.5];
    ``max_error = max(error_2..error_4)`` (LF is the reference). ``period_s`` is the
    mean LF period. Any non-finite hip sample, or a leg that does not oscillate, gives
    NaN rather than a number.
    """
    hip = np.asarray(hip_angle, dtype=float)
    intended = np.asarray(intended_lags, dtype=float)
    n = hip.shape[1]
    nan = (math.nan,) * n
    if not np.all(np.isfinite(hip)):
        return GaitPhase(nan, nan, math.nan, math.nan, 0)
    rep = phase.measure(hip - hip.mean(axis=0), dt, ref=0)
    err = rep.errors(intended)
    max_err = float(np.max(err[1:])) if n > 1 else 0.0
    return GaitPhase(
        lags=tuple(float(v) for v in rep.lags),
        errors=tuple(float(v) for v in err),
        max_error=max_err,
        period_s=float(rep.periods[0]),
        cycles=int(rep.cycles),
    )


def duty_factor(foot_contact) -> tuple[float, ...]:
    """Fraction of window samples each foot is in contact, per leg, in [0, 1].

    Each sample stands for one control period, so this equals the summed contact time
    of :func:`footfall` over the window length. NaN contact samples give NaN.
    """
    c = contact_float(foot_contact)
    return tuple(float(v) for v in np.mean(c, axis=0))


def footfall(rec, settle: float = DEFAULT_SETTLE_S) -> dict[str, list[tuple[float, float]]]:
    """Contact intervals of each foot over the window, for a gait (footfall) diagram.

    Each sample ``i`` stands for ``[t_i, t_i + dt)``; a run of contact samples
    ``i..j`` becomes the interval ``(t_i, t_j + dt)``. Intervals that began before the
    window start at the window's first sample. Non-finite contact samples count as no
    contact here (the run is flagged as fallen by :func:`compute_metrics`).

    Returns:
        ``{"LF": [(t_start, t_end), ...], "RF": ..., "LH": ..., "RH": ...}``, seconds,
        in time order.
    """
    r = as_recording(rec)
    check_settle(settle)
    w = window(r.t, settle)
    t = r.t[w]
    c = contact_float(r.foot_contact[w]) == 1.0
    dt = r.dt
    out: dict[str, list[tuple[float, float]]] = {}
    for j, leg in enumerate(LEGS):
        x = np.concatenate(([False], c[:, j], [False])).astype(np.int8)
        d = np.diff(x)
        starts = np.flatnonzero(d == 1)
        ends = np.flatnonzero(d == -1) - 1
        out[leg] = [(float(t[a]), float(t[b] + dt)) for a, b in zip(starts, ends)]
    return out


