"""Metrics of one recorded run: stability, energy, speed and gait.

Section 5 of Tokiwa & Yamakawa ends with the 8 constraint-satisfying modes and "From
these 8 modes, one suitable mode should be selected based on some evaluation criteria,
e.g. energy consumption." This module turns one physics recording of one mode into the
numbers such criteria need; :mod:`cpg_mj.selection.scoring` maps them to bounded terms and picks a
mode.

Recording
    A :class:`cpg_mj.sim.recording.Recording` (or a mapping of its fields, or an ``.npz``
    path), sampled at control rate; the metrics need ``t``, ``torso_pos``,
    ``torso_quat``, ``torso_up``, ``hip_angle``, ``foot_contact``, ``power``, ``mass``
    and, if present, ``failure`` and ``failure_time``.

Window
    Runs begin with a ramp-in. Every metric is computed over the samples with
    ``t >= settle`` (the *window*), except the fall check, which uses the whole run.

Heading
    The robot starts heading +x; the *start heading* is the yaw of ``torso_quat[0]``
    (ZYX Euler). Forward and lateral displacements are measured along and across it.

Failure
    A run has *fallen* if the :class:`FallRule` fires, if the simulation recorded a
    ``failure``, or if any per-sample field holds a non-finite value (a diverged
    simulation). Non-finite values are never hidden: a metric computed over them stays
    NaN rather than becoming a number, and the run counts as fallen.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from cpg_mj.metrics.footfalls import footfall_measures
from cpg_mj.metrics.physics import (
    DEFAULT_SETTLE_S,
    FallRule,
    check_settle,
    contact_float,
    cost_of_transport,
    detect_fall,
    duty_factor,
    forward_speed,
    froude,
    gait_phase,
    heading_change_deg,
    height_stats,
    is_advancing,
    mean_power,
    planar_displacement,
    positive_number,
    quat_to_rpy,
    roll_pitch_rms_deg,
    torso_up_stats,
    window,
    work,
)
from cpg_mj.network.modes import LEGS
from cpg_mj.robots.motor import DEFAULT_MOTOR, MotorModel, electrical_energy, positive_work
from cpg_mj.sim.recording import PER_SAMPLE_FIELDS, Recording, as_recording
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.io import json_safe

__all__ = ["Recording", "as_recording", "PER_SAMPLE_FIELDS", "json_safe"]  # re-exported

# --------------------------------------------------------------------------------------
# All metrics of one run


@dataclasses.dataclass(frozen=True)
class Metrics:
    """Every metric of one run; window metrics are over ``t >= settle``.

    Attributes:
        upright: the run did not fall (:func:`detect_fall`, whole run).
        fell_at: time of the fall, s, or None.
        fall_reason: why it fell ('' if upright).
        min_torso_up: minimum torso z-axis . world z over the window.
        mean_torso_up: mean of the same.
        roll_rms_deg: RMS roll about the body forward axis, deg.
        pitch_rms_deg: RMS pitch about the lateral axis, deg.
        height_std_m: std of torso height, m.
        height_range_m: max - min torso height, m.
        work_j: actuator work, J.
        cot: cost of transport E / (m g d), dimensionless; ``inf`` if not advancing.
        mean_power_w: work / window duration, W.
        forward_distance_m: displacement along the start heading, m.
        forward_speed_mps: forward_distance / window duration, m/s.
        lateral_drift_m: displacement across the start heading (left positive), m.
        heading_change_deg: yaw at the window end minus the start heading, deg.
        froude: forward_speed^2 / (g hip_height).
        advancing: forward distance > MIN_DISTANCE_M and speed >= MIN_SPEED_MPS.
        phase_lags: achieved lag of each leg behind LF, cycles in [0, 1).
        phase_errors: circular error of each leg's lag against the intended, cycles.
        phase_error_cycles: max of phase_errors over legs RF, LH, RH, in [0, 0.5].
        gait_period_s: mean LF hip period, s.
        gait_cycles: number of LF cycles the lags were averaged over.
        duty_factor: fraction of the window each foot is in contact (LF, RF, LH, RH).
        duty_factor_mean: mean of duty_factor.
        settle_s: start of the window, s.
        duration_s: window length (last - first window sample), s.
        positive_work_j: positive mechanical work (:mod:`cpg_mj.robots.motor`), J; NaN if the
            recording has no ``actuator_power``.
        electrical_energy_j: electrical energy with motor Joule heating, J.
        cot_positive: positive work / (m g d).
        cot_electrical: electrical energy / (m g d).
        touchdown_lags: lag of each foot's touchdown behind LF, cycles
            (:mod:`cpg_mj.metrics.footfalls`).
        touchdown_lag_errors: circular error of each against the intended lag, cycles.
        touchdowns_per_cycle: mean touchdowns per gait cycle of each foot (1: clean).
        footfall_error_cycles: max of touchdown_lag_errors over RF, LH, RH.
        slip_ratio: mean slip speed of the loaded feet over the torso's mean horizontal
            speed (:mod:`cpg_mj.metrics.slip`); NaN until the evaluation measures it
            (it needs the robot's model).
        hind_duty_factor: mean duty factor of LH and RH.
        limb_phase: Hildebrand's limb phase (fore touchdown after ipsilateral hind), cycles.
        walking: hind duty factor > 0.5 (Hildebrand: walking; else running).
        gait_class: Hildebrand's class of the footfalls (``"lateral-sequence walk"``,
            ``"walking trot"``, ``"bound"``, ...).
    """

    upright: bool
    fell_at: float | None
    fall_reason: str
    min_torso_up: float
    mean_torso_up: float
    roll_rms_deg: float
    pitch_rms_deg: float
    height_std_m: float
    height_range_m: float
    work_j: float
    cot: float
    mean_power_w: float
    forward_distance_m: float
    forward_speed_mps: float
    lateral_drift_m: float
    heading_change_deg: float
    froude: float
    advancing: bool
    phase_lags: tuple[float, ...]
    phase_errors: tuple[float, ...]
    phase_error_cycles: float
    gait_period_s: float
    gait_cycles: int
    duty_factor: tuple[float, ...]
    duty_factor_mean: float
    settle_s: float
    duration_s: float
    positive_work_j: float = math.nan
    electrical_energy_j: float = math.nan
    cot_positive: float = math.nan
    cot_electrical: float = math.nan
    touchdown_lags: tuple[float, ...] = (math.nan,) * 4
    touchdown_lag_errors: tuple[float, ...] = (math.nan,) * 4
    touchdowns_per_cycle: tuple[float, ...] = (math.nan,) * 4
    footfall_error_cycles: float = math.nan
    hind_duty_factor: float = math.nan
    limb_phase: float = math.nan
    walking: bool = False
    gait_class: str = "undetermined"
    slip_ratio: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (``json.dumps(..., allow_nan=False)`` works).

        Tuples become lists; non-finite floats become the strings ``"inf"``, ``"-inf"``
        or ``"nan"`` (strict JSON has no such numbers; ``float()`` reads them back, as
        does :meth:`from_dict`).
        """
        return {f.name: json_safe(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Metrics":
        """Inverse of :meth:`to_dict`.

        Raises:
            ParameterError: a field is missing or unknown.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ParameterError(f"metrics: unknown field {unknown[0]!r}")
        kw = {}
        for f in dataclasses.fields(cls):
            if f.name not in d:
                if f.default is not dataclasses.MISSING:  # a field added later keeps its default
                    continue
                raise ParameterError(f"metrics: missing field {f.name!r}")
            v = d[f.name]
            if f.name in ("upright", "advancing", "walking"):
                kw[f.name] = bool(v)
            elif f.name in ("fall_reason", "gait_class"):
                kw[f.name] = str(v)
            elif f.name == "gait_cycles":
                kw[f.name] = int(v)
            elif f.name == "fell_at":
                kw[f.name] = None if v is None else float(v)
            elif isinstance(v, (list, tuple)):
                kw[f.name] = tuple(float(x) for x in v)
            else:
                kw[f.name] = float(v)
        return cls(**kw)


def compute_metrics(
    rec,
    *,
    intended_lags,
    standing_height: float,
    hip_height: float,
    settle: float = DEFAULT_SETTLE_S,
    fall: FallRule = FallRule(),
    motor: MotorModel | None = None,
) -> Metrics:
    """All metrics of one run (see :class:`Metrics` and each metric's function).

    Args:
        rec: the recording (mapping, ``.npz`` path or :class:`Recording`).
        intended_lags: intended lag of each leg behind LF, cycles, shape (4,), e.g.
            ``TransitionMatrix.intended_lags`` (a ``TransitionMatrix`` is accepted too).
        standing_height: torso height when standing, m (for the fall rule).
        hip_height: hip height, m: the leg length ``l`` of the Froude number.
        settle: ramp-in time excluded from the window, s.
        fall: the fall rule (applied to the whole run).
        motor: the motor model of the electrical estimate (default
            :data:`cpg_mj.robots.motor.DEFAULT_MOTOR`).

    Raises:
        ParameterError: a bad recording or argument; or a run that did not fall but
            has fewer than 2 samples at ``t >= settle``.
    """
    r = as_recording(rec)
    standing_height = positive_number(standing_height, "standing_height")
    hip_height = positive_number(hip_height, "hip_height")
    settle = check_settle(settle)
    if not isinstance(fall, FallRule):
        raise ParameterError(f"fall must be a FallRule, got {type(fall).__name__}")
    intended = _intended(intended_lags)
    fell_at, reason = detect_fall(r, standing_height, fall)
    w = window(r.t, settle)
    n = int(np.count_nonzero(w))
    if n < 2:
        if fell_at is None:
            raise ParameterError(
                f"settle={settle:g} s leaves {n} sample(s) in the window; "
                f"the run ends at t={r.t[-1]:g} s"
            )
        return _fallen_without_window(fell_at, reason, settle)
    body = _body_measures(r, w, hip_height, DEFAULT_MOTOR if motor is None else motor)
    return Metrics(upright=fell_at is None, fell_at=fell_at, fall_reason=reason, settle_s=settle,
                   **body, **_gait_measures(r, w, intended))


def _intended(intended_lags) -> np.ndarray:
    """The intended lags as an array of shape (4,) (a TransitionMatrix's are taken)."""
    if hasattr(intended_lags, "intended_lags"):
        intended_lags = intended_lags.intended_lags
    try:
        intended = np.asarray(intended_lags, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"intended_lags must be {len(LEGS)} numbers, got {intended_lags!r}"
        ) from None
    if intended.shape != (len(LEGS),):
        raise ParameterError(
            f"intended_lags must have shape ({len(LEGS)},), got {intended.shape}"
        )
    return intended


def _body_measures(r, w, hip_height: float, motor: MotorModel) -> dict:
    """The torso's, the energy's and the speed's metrics over the window ``w``."""
    t = r.t[w]
    duration = float(t[-1] - t[0])
    heading = float(quat_to_rpy(r.torso_quat[0])[2])
    min_up, mean_up = torso_up_stats(r.torso_up[w])
    roll_rms, pitch_rms = roll_pitch_rms_deg(r.torso_quat[w])
    h_std, h_range = height_stats(r.torso_pos[w, 2])
    e = work(t, r.power[w])
    fwd, lat = planar_displacement(r.torso_pos[w], heading)
    v = forward_speed(fwd, duration)
    # yaw change is read from the end points: only defined if the path between is finite
    quat_ok = bool(np.all(np.isfinite(r.torso_quat[w])))
    end_yaw = float(quat_to_rpy(r.torso_quat[w][-1])[2]) if quat_ok else math.nan
    ap = None if r.actuator_power is None else r.actuator_power[w]
    af = None if r.actuator_force_sq is None else r.actuator_force_sq[w]
    e_pos = positive_work(t, ap)
    e_el = electrical_energy(t, ap, af, motor)
    return dict(
        min_torso_up=min_up,
        mean_torso_up=mean_up,
        roll_rms_deg=roll_rms,
        pitch_rms_deg=pitch_rms,
        height_std_m=h_std,
        height_range_m=h_range,
        work_j=e,
        cot=cost_of_transport(e, r.mass, fwd, duration),
        mean_power_w=mean_power(e, duration),
        forward_distance_m=fwd,
        forward_speed_mps=v,
        lateral_drift_m=lat,
        heading_change_deg=heading_change_deg(heading, end_yaw),
        froude=froude(v, hip_height),
        advancing=is_advancing(fwd, duration),
        duration_s=duration,
        positive_work_j=e_pos,
        electrical_energy_j=e_el,
        cot_positive=cost_of_transport(e_pos, r.mass, fwd, duration),
        cot_electrical=cost_of_transport(e_el, r.mass, fwd, duration),
    )


def _gait_measures(r, w, intended: np.ndarray) -> dict:
    """The legs' metrics over the window ``w``: phase lags, duty factors, footfalls."""
    t = r.t[w]
    gp = gait_phase(r.hip_angle[w], r.dt, intended)
    duty = duty_factor(contact_float(r.foot_contact[w]))
    period = 1.0 / r.frequency_hz if math.isfinite(r.frequency_hz) and r.frequency_hz > 0 else gp.period_s
    ff = footfall_measures(t, r.foot_contact[w], period, intended, r.dt)
    return dict(
        phase_lags=gp.lags,
        phase_errors=gp.errors,
        phase_error_cycles=gp.max_error,
        gait_period_s=gp.period_s,
        gait_cycles=gp.cycles,
        duty_factor=duty,
        duty_factor_mean=float(np.mean(duty)),
        touchdown_lags=ff.touchdown_lags,
        touchdown_lag_errors=ff.touchdown_lag_errors,
        touchdowns_per_cycle=ff.touchdowns_per_cycle,
        footfall_error_cycles=ff.footfall_error_cycles,
        hind_duty_factor=ff.hind_duty_factor,
        limb_phase=ff.limb_phase,
        walking=ff.walking,
        gait_class=ff.gait_class,
    )


def _fallen_without_window(fell_at: float, reason: str, settle: float) -> Metrics:
    """Metrics of a run that fell and ended before its window had two samples."""
    nan = math.nan
    legs = (nan,) * len(LEGS)
    return Metrics(
        upright=False, fell_at=fell_at, fall_reason=reason,
        min_torso_up=nan, mean_torso_up=nan, roll_rms_deg=nan, pitch_rms_deg=nan,
        height_std_m=nan, height_range_m=nan, work_j=nan, cot=nan, mean_power_w=nan,
        forward_distance_m=nan, forward_speed_mps=nan, lateral_drift_m=nan,
        heading_change_deg=nan, froude=nan, advancing=False,
        phase_lags=legs, phase_errors=legs, phase_error_cycles=nan, gait_period_s=nan,
        gait_cycles=0, duty_factor=legs, duty_factor_mean=nan,
        settle_s=settle, duration_s=nan,
    )  # fmt: skip
