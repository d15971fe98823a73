"""From CPG outputs to joint targets: the leg mapping.

CPG_i drives leg i (CPG1 -> LF, CPG2 -> RF, CPG3 -> LH, CPG4 -> RH). Its output ``x_i`` is
the hip's fore-aft swing; the knee lifts the foot while the hip swings forward.

On the limit cycle ``x ~ a cos(theta)`` and, with ``v = dx/dt`` in the network's units and
``omega`` its angular frequency, ``v / omega ~ -a sin(theta)``. So the oscillator phase is

    theta = atan2(-v / omega, x)            (cycles: phi = theta / 2 pi mod 1)

and the hip moves forward fastest (``v`` at its maximum) at ``phi = 3/4``: mid-swing.
The foot is lifted in a window of width ``1 - duty_factor`` cycles centred there and is
down for the remaining ``duty_factor`` of the cycle (stance, hip pushing back).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number

SWING_CENTRE = 0.75
"""Phase (cycles, ``theta / 2 pi``) of the maximum forward hip velocity: mid-swing."""

MAPPING_BOUNDS = {
    "hip_amplitude": {"ge": 0.0, "le": math.pi / 2},
    "knee_lift": {"ge": 0.0, "le": math.pi / 2},
    "duty_factor": {"gt": 0.0, "lt": 1.0},
}
"""Bounds of the leg mapping's fields (hip and knee in rad, duty factor a fraction)."""


@dataclasses.dataclass(frozen=True)
class LegMapping:
    """How a CPG output becomes hip and knee offsets.

    Defaults are those measured stable on the ``quadruped`` robot in all 8 paper modes
    at 2 Hz (``experiments/tune_robot.py``; see ``assets/README.md``).

    Attributes:
        hip_amplitude: half the fore-aft hip swing at full CPG amplitude (rad), in
            [0, pi/2].
        knee_lift: knee offset at mid-swing, positive = lift (rad), in [0, pi/2].
        duty_factor: fraction of each cycle the foot is down, 0 < d < 1.
    """

    hip_amplitude: float = dataclasses.field(default=0.25, metadata={"help": "hip swing amplitude, rad"})
    knee_lift: float = dataclasses.field(default=0.4, metadata={"help": "knee lift at mid-swing, rad"})
    duty_factor: float = dataclasses.field(default=0.7, metadata={"help": "fraction of the cycle a foot is down"})

    def __post_init__(self):
        for name in MAPPING_BOUNDS:
            _check(self, name)

    @property
    def swing_fraction(self) -> float:
        """Width of the lift window (cycles): ``1 - duty_factor``."""
        return 1.0 - self.duty_factor


def _check(obj, field: str):
    """``number`` with :data:`MAPPING_BOUNDS`, the bound said as an interval."""
    name = f"mapping.{field}"
    value = number(getattr(obj, field), name)
    bounds = MAPPING_BOUNDS[field]
    try:
        number(value, name, **bounds)
    except ParameterError:
        lo, hi = bounds.get("ge", bounds.get("gt")), bounds.get("le", bounds.get("lt"))
        lb, rb = ("[" if "ge" in bounds else "("), ("]" if "le" in bounds else ")")
        raise ParameterError(f"{name} must be in {lb}{lo:g}, {hi:g}{rb}, got {value!r}") from None
    object.__setattr__(obj, field, value)


def oscillator_phase(x, v, omega: float) -> np.ndarray:
    """Phase of an oscillator from its output and derivative, in cycles in [0, 1).

    ``phi = atan2(-v / omega, x) / (2 pi) mod 1``: 0 at the maximum of ``x``, 1/4 at its
    falling zero crossing, 3/4 at the rising one (fastest increase of ``x``).
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    return np.mod(np.arctan2(-v / omega, x) / (2.0 * np.pi), 1.0)


def lift_window(phase, duty_factor: float) -> np.ndarray:
    """The knee-lift window in [0, 1] at each phase (cycles).

    A raised cosine of width ``w = 1 - duty_factor`` cycles centred on
    :data:`SWING_CENTRE`: with ``s`` the phase's circular distance from the centre,

        window = (1 + cos(2 pi s / w)) / 2   for |s| < w / 2,   0 otherwise.

    It is 1 at mid-swing, falls smoothly (zero slope) to 0 at both ends of the window, and
    is exactly 0 for a fraction ``duty_factor`` of the cycle.
    """
    w = 1.0 - duty_factor
    s = np.mod(np.asarray(phase, dtype=float) - SWING_CENTRE + 0.5, 1.0) - 0.5
    inside = np.abs(s) < 0.5 * w
    return np.where(inside, 0.5 * (1.0 + np.cos(2.0 * np.pi * s / w)), 0.0)


def leg_targets(mapping: LegMapping, x, v, amplitude: float, omega: float, ramp=1.0):
    """Hip and knee offsets (rad) of each leg from the CPG outputs.

    Args:
        mapping: the leg mapping.
        x: CPG outputs ``x_i``, array (..., 4), network units.
        v: their time derivatives ``dx_i/dt``, array (..., 4), network units.
        amplitude: the CPG's limit-cycle amplitude ``2A`` (``x / amplitude`` in [-1, 1]).
        omega: the CPG's angular frequency ``B`` (``v / omega`` has the scale of ``x``).
        ramp: in [0, 1], scales the motion in from standing; a scalar or an array
            broadcastable to (..., 1).

    Returns:
        ``(hip_offset, knee_offset)``, arrays of the broadcast shape (..., 4):

        * ``hip_offset = hip_amplitude * ramp * x / amplitude``, positive = foot forward;
        * ``knee_offset = knee_lift * ramp * lift_window(phase, duty_factor)``, positive =
          lift, with ``phase = oscillator_phase(x, v, omega)``: a raised-cosine window of
          width ``1 - duty_factor`` cycles centred on the maximum forward hip velocity,
          zero (foot down) for the other ``duty_factor`` of the cycle.

    Raises:
        ParameterError: ``amplitude`` or ``omega`` is not a positive finite number.
    """
    for name, value in (("amplitude", amplitude), ("omega", omega)):
        if not (np.isscalar(value) and np.isfinite(value) and value > 0):
            raise ParameterError(
                f"leg_targets: {name} must be a positive finite number, got {value!r}"
            )
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    ramp = np.asarray(ramp, dtype=float)
    hip = (mapping.hip_amplitude / amplitude) * ramp * x
    window = lift_window(oscillator_phase(x, v, omega), mapping.duty_factor)
    knee = mapping.knee_lift * ramp * window
    shape = np.broadcast_shapes(hip.shape, knee.shape)
    if hip.shape != shape:
        hip = np.broadcast_to(hip, shape).copy()
    if knee.shape != shape:
        knee = np.broadcast_to(knee, shape).copy()
    return hip, knee
