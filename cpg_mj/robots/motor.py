"""Honest energy: positive and absolute mechanical work, and an electrical estimate.

The simulation records, per control step and actuator, the mean over physics substeps of
the signed power ``P_j = f_j v_j`` (``actuator_power``, W) and of ``f_j^2``
(``actuator_force_sq``), besides today's ``power = sum_j |f_j v_j|``. From these:

* **absolute mechanical work** ``E_abs = integral sum_j |P_j| dt`` (the ``work_j`` of
  :mod:`cpg_mj.metrics.measures`): braking costs as much as driving, the cost of actuators that
  cannot recover energy;
* **positive mechanical work** ``E_pos = integral sum_j max(P_j, 0) dt``: what the motors
  put in; negative work is taken as free (ideal, lossless absorption);
* **electrical energy** with motor Joule heating (Seok et al. 2015, IEEE/ASME Trans.
  Mechatronics 20:1117, "Design principles for energy-efficient legged locomotion"):
  a joint torque ``tau`` behind a gear of ratio ``N`` needs a motor current
  ``i = tau / (N k_t)``, which heats the winding by ``i^2 R``; with no regeneration,
  ``P_el = sum_j max(P_j + R (tau_j / (N k_t))^2, 0)`` and ``E_el = integral P_el dt``.

Each gives a cost of transport ``E / (m g d)``. The max is taken per control step on
substep means (the substeps are 2 ms on our robot), so a sign change within one control
step is averaged, a small underestimate of ``E_pos``; ``E_abs`` is exact per substep.

The motor model is per robot (:attr:`cpg_mj.robots.spec.RobotSpec.motor`); robots without one
get :data:`DEFAULT_MOTOR`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number


@dataclasses.dataclass(frozen=True)
class MotorModel:
    """A geared DC/BLDC motor per actuator, for Joule heating.

    Attributes:
        torque_constant_nm_per_a: motor torque per ampere (N m/A), > 0.
        winding_resistance_ohm: winding (phase) resistance (ohm), >= 0.
        gear_ratio: joint torque / motor torque, > 0.
    """

    torque_constant_nm_per_a: float = 0.068
    winding_resistance_ohm: float = 0.17
    gear_ratio: float = 6.0

    def __post_init__(self):
        object.__setattr__(self, "torque_constant_nm_per_a",
                           number(self.torque_constant_nm_per_a, "motor.torque_constant_nm_per_a", gt=0, le=100))
        object.__setattr__(self, "winding_resistance_ohm",
                           number(self.winding_resistance_ohm, "motor.winding_resistance_ohm", ge=0, le=1000))
        object.__setattr__(self, "gear_ratio", number(self.gear_ratio, "motor.gear_ratio", gt=0, le=1000))

    @property
    def joule_coefficient(self) -> float:
        """``R / (N k_t)^2``: Joule heating (W) per joint torque squared ((N m)^2)."""
        return self.winding_resistance_ohm / (self.gear_ratio * self.torque_constant_nm_per_a) ** 2


DEFAULT_MOTOR = MotorModel()
"""Assumed actuator of a Go1 / Mini Cheetah-sized robot: torque constant 0.068 N m/A,
winding resistance 0.17 ohm, gear ratio 6 (the order of the Mini Cheetah actuator of
Katz, Di Carlo and Kim, ICRA 2019). Assumed, not measured on our model: the electrical
estimate is as good as these numbers."""


def positive_work(t, actuator_power) -> float:
    """``integral sum_j max(P_j, 0) dt`` (J), trapezoid rule; NaN without the data."""
    if actuator_power is None:
        return math.nan
    p = np.clip(np.asarray(actuator_power, dtype=float), 0.0, None).sum(axis=1)
    return float(np.trapezoid(p, np.asarray(t, dtype=float)))


def electrical_energy(t, actuator_power, actuator_force_sq, motor: MotorModel = DEFAULT_MOTOR) -> float:
    """``integral sum_j max(P_j + R tau_j^2 / (N k_t)^2, 0) dt`` (J); NaN without the data."""
    if actuator_power is None or actuator_force_sq is None:
        return math.nan
    if not isinstance(motor, MotorModel):
        raise ParameterError(f"motor must be a MotorModel, got {type(motor).__name__}")
    p = np.asarray(actuator_power, dtype=float) + motor.joule_coefficient * np.asarray(actuator_force_sq, dtype=float)
    return float(np.trapezoid(np.clip(p, 0.0, None).sum(axis=1), np.asarray(t, dtype=float)))
