"""From CPG outputs to joint targets: the leg mapping.

CPG_i drives leg i (CPG1 -> LF, CPG2 -> RF, CPG3 -> LH, CPG4 -> RH). Its output ``x_i`` is
the hip's fore-aft swing; the knee lifts the foot while the hip swings forward.

On the limit cycle ``x ~ a cos(theta)`` and, with ``v = dx/dt`` in the network's units and
``omega`` its angular frequency, ``v / omega ~ -a sin(theta)``. So the oscillator phase is

    theta = atan2(-v / omega, x)            (cycles: phi = theta / 2 pi mod 1)

and the hip moves forward fastest (``v`` at its maximum) at ``phi = 3/4``: mid-swing.

Two shapes (``LegMapping.shape``):

``"sine"``
    ``hip = hip_amplitude x / 2A``: a symmetric sinusoid, so the hip retracts (stance) for
    exactly half of every cycle whatever the duty factor; the foot is lifted in a window
    of width ``1 - duty_factor`` cycles centred on mid-swing, and ``duty_factor`` only
    narrows that window (less clearance, not a longer stance).
``"warped"``
    A phase-warped hip (stance/swing modulation as in Righetti & Ijspeert's CPGs): the
    phase is warped, ``psi = phi / (2 d)`` over stance ``phi in [0, d)`` and ``psi = 1/2 +
    (phi - d) / (2 (1 - d))`` over swing, with ``d = duty_factor``, and ``hip =
    hip_amplitude cos(2 pi psi)``. The hip retracts over ``d T`` and protracts over ``(1 -
    d) T``; the switches fall at the hip's extremes, where its velocity is zero on both
    sides, so the target is smooth (C1). The knee lifts during swing only, a raised cosine
    over the whole swing. The foot is most forward at ``phi = 0`` in every shape, so
    touchdowns keep the network's phases.
``"linear"``
    The hip sweeps back at a constant angular velocity over the stance, ``p = 1 - 2 phi /
    d``, as a foot that stays put under a body moving at a steady speed needs (the warped
    hip's cosine is still at both ends of the stance and fastest in its middle, so the
    foot must slide or the body surge). The swing returns it along the cubic that leaves
    and meets the stance's velocity (``p(s) = -4 s^3 + 6 s^2 - 1 + m (2 s^3 - 3 s^2 + s)``,
    ``s = (phi - d) / (1 - d)``, ``m = -2 (1 - d) / d``), so the target is C1; it overshoots
    the stance's ends by a few percent of the swing (2% at ``d = 0.7``). ``hip =
    hip_amplitude r p`` and the knee as for ``"warped"``.
"""

from __future__ import annotations

import dataclasses
import functools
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
"""Bounds of the leg mapping's numeric fields (hip and knee in rad, duty factor a fraction)."""

SHAPES = ("sine", "warped", "linear")
"""The hip shapes (see the module docstring)."""


@dataclasses.dataclass(frozen=True)
class LegMapping:
    """How a CPG output becomes hip and knee offsets.

    The amplitudes and duty factor are those measured stable on the ``quadruped`` robot in
    all 8 paper modes at 2 Hz (``experiments/tune_robot.py``; ``assets/robots/quadruped.md``).
    The default shape is ``"warped"``: with it every registered robot keeps every mode
    upright, faster, cheaper and with less foot slip than with ``"sine"``
    (``experiments/mapping_shapes.py``; docs/robots.md); ``"sine"`` reproduces runs made
    before.

    Attributes:
        hip_amplitude: half the fore-aft hip swing at full CPG amplitude (rad), in
            [0, pi/2].
        knee_lift: knee offset at mid-swing, positive = lift (rad), in [0, pi/2].
        duty_factor: fraction of each cycle the foot is down, 0 < d < 1 (``"sine"``: the
            width of the lift window only; ``"warped"``: the hip's stance fraction).
        shape: ``"sine"``, ``"warped"`` or ``"linear"`` (see the module docstring).
    """

    hip_amplitude: float = dataclasses.field(default=0.25, metadata={"help": "hip swing amplitude, rad"})
    knee_lift: float = dataclasses.field(default=0.4, metadata={"help": "knee lift at mid-swing, rad"})
    duty_factor: float = dataclasses.field(default=0.7, metadata={"help": "fraction of the cycle a foot is down"})
    shape: str = dataclasses.field(default="warped", metadata={"help": "hip shape", "choices": SHAPES})

    def __post_init__(self):
        for name in MAPPING_BOUNDS:
            _check(self, name)
        if self.shape not in SHAPES:
            raise ParameterError(f"mapping.shape must be one of {', '.join(SHAPES)}, got {self.shape!r}")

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


def linear_hip(phase, duty_factor) -> np.ndarray:
    """The ``"linear"`` hip in [-1, 1] (a few percent beyond in swing) at each phase: a
    constant-velocity stance from 1 to -1 over ``[0, d)``, a C1 cubic swing back."""
    phi = np.mod(np.asarray(phase, dtype=float), 1.0)
    d = np.asarray(duty_factor, dtype=float)
    stance = 1.0 - 2.0 * (phi / d)
    s = (phi - d) / (1.0 - d)
    m = -2.0 * (1.0 - d) / d
    swing = ((-4.0 * s + 6.0) * s) * s - 1.0 + m * (((2.0 * s - 3.0) * s + 1.0) * s)
    return np.where(phi < d, stance, swing)


SHAPE_CODES = {"sine": 0, "warped": 1, "linear": 2}
"""Each shape's code in :attr:`MappingBatch.columns` (the compiled kernels' switch)."""


def warped_phase(phase, duty_factor: float) -> np.ndarray:
    """The warped phase ``psi`` in [0, 1): stance ``[0, d)`` maps onto ``[0, 1/2)``, swing
    ``[d, 1)`` onto ``[1/2, 1)`` (both linear)."""
    phi = np.mod(np.asarray(phase, dtype=float), 1.0)
    d = np.asarray(duty_factor, dtype=float)
    return np.where(phi < d, 0.5 * phi / d, 0.5 + 0.5 * (phi - d) / (1.0 - d))


@dataclasses.dataclass(frozen=True)
class MappingBatch:
    """One leg mapping per simulation, as columns: each numeric field an array (n, 1) that
    broadcasts against the CPG outputs (n, 4); ``shapes`` the shape of each simulation."""

    hip_amplitude: np.ndarray
    knee_lift: np.ndarray
    duty_factor: np.ndarray
    shapes: tuple[str, ...]

    @classmethod
    def of(cls, mappings) -> "MappingBatch":
        """The batch of a sequence of :class:`LegMapping`."""
        mappings = list(mappings)
        if not mappings or not all(isinstance(m, LegMapping) for m in mappings):
            raise ParameterError("mappings must be a non-empty sequence of LegMapping")

        def col(name):
            return np.array([[getattr(m, name)] for m in mappings], dtype=float)

        return cls(col("hip_amplitude"), col("knee_lift"), col("duty_factor"), tuple(m.shape for m in mappings))

    def shape_mask(self, shape: str) -> np.ndarray:
        """(n, 1): which simulations' mapping has ``shape``."""
        return np.array([s == shape for s in self.shapes]).reshape(-1, 1)

    @functools.cached_property
    def columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(n,) contiguous: hip amplitude, knee lift, duty factor, and the shape's code
        (:data:`SHAPE_CODES`)."""
        codes = np.array([SHAPE_CODES[s] for s in self.shapes], dtype=np.int64)
        return tuple(np.ascontiguousarray(c[:, 0]) for c in (self.hip_amplitude, self.knee_lift,
                                                              self.duty_factor)) + (codes,)

    @functools.cached_property
    def has_linear(self) -> bool:
        """Whether any simulation's mapping has the linear hip."""
        return "linear" in self.shapes

    def with_row(self, i: int, mapping: LegMapping) -> "MappingBatch":
        """A copy with simulation ``i``'s mapping replaced."""
        cols = {}
        for name in ("hip_amplitude", "knee_lift", "duty_factor"):
            a = getattr(self, name).copy()
            a[i, 0] = getattr(mapping, name)
            cols[name] = a
        shapes = list(self.shapes)
        shapes[i] = mapping.shape
        return MappingBatch(**cols, shapes=tuple(shapes))


def leg_targets(mapping: LegMapping | MappingBatch, x, v, amplitude: float, omega: float, ramp=1.0,
                radius_cap: float | None = None):
    """Hip and knee offsets (rad) of each leg from the CPG outputs.

    Args:
        mapping: the leg mapping, or a :class:`MappingBatch` of one per row of ``x``.
        x: CPG outputs ``x_i``, array (..., 4), network units.
        v: their time derivatives ``dx_i/dt``, array (..., 4), network units.
        amplitude: the CPG's limit-cycle amplitude ``2A`` (``x / amplitude`` in [-1, 1]).
        omega: the CPG's angular frequency ``B`` (``v / omega`` has the scale of ``x``).
        ramp: in [0, 1], scales the motion in from standing; a scalar or an array
            broadcastable to (..., 1).
        radius_cap: the largest normalised radius ``r`` the ``"warped"`` and ``"linear"``
            hips follow (None: any). A CPG relocking after a mode switch swells above its
            limit cycle, and a hip that followed it would swing those legs harder than the
            gait's amplitude (``SimConfig.hip_radius_cap``). The ``"sine"`` hip is the CPG
            output itself and is not capped.

    Returns:
        ``(hip_offset, knee_offset)``, arrays of the broadcast shape (..., 4):

        * ``hip_offset = hip_amplitude * ramp * x / amplitude``, positive = foot forward;
        * ``knee_offset = knee_lift * ramp * lift_window(phase, duty_factor)``, positive =
          lift, with ``phase = oscillator_phase(x, v, omega)``: a raised-cosine window of
          width ``1 - duty_factor`` cycles centred on the maximum forward hip velocity,
          zero (foot down) for the other ``duty_factor`` of the cycle;

        for ``shape = "warped"``, ``hip_offset = hip_amplitude * ramp * r cos(2 pi psi)``
        with ``psi = warped_phase(phase, duty_factor)`` and ``r`` the oscillator's
        normalised radius (1 on the limit cycle, so a network still growing onto it moves
        the hip less), and ``knee_offset = knee_lift * ramp * lift_window(psi, 1/2)``;
        for ``shape = "linear"``, ``hip_offset = hip_amplitude * ramp * r *
        linear_hip(phase, duty_factor)`` and the knee as for ``"warped"``.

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
    phase = oscillator_phase(x, v, omega)
    batch = isinstance(mapping, MappingBatch)
    masks = {s: mapping.shape_mask(s) if batch else np.array([[mapping.shape == s]]) for s in SHAPES}
    hip = knee = None
    if not masks["sine"].all():
        psi = warped_phase(phase, mapping.duty_factor)
        radius = np.hypot(x, v / omega) / amplitude
        if radius_cap is not None:
            radius = np.minimum(radius, radius_cap)
        knee = mapping.knee_lift * ramp * lift_window(psi, 0.5)
        if masks["warped"].any():
            hip = mapping.hip_amplitude * ramp * radius * np.cos(2.0 * np.pi * psi)
        if masks["linear"].any():
            hip_l = mapping.hip_amplitude * ramp * radius * linear_hip(phase, mapping.duty_factor)
            hip = hip_l if hip is None else np.where(masks["linear"], hip_l, hip)
    if masks["sine"].any():
        hip_s = (mapping.hip_amplitude / amplitude) * ramp * x
        knee_s = mapping.knee_lift * ramp * lift_window(phase, mapping.duty_factor)
        hip = hip_s if hip is None else np.where(masks["sine"], hip_s, hip)
        knee = knee_s if knee is None else np.where(masks["sine"], knee_s, knee)
    shape = np.broadcast_shapes(hip.shape, knee.shape)
    if hip.shape != shape:
        hip = np.broadcast_to(hip, shape).copy()
    if knee.shape != shape:
        knee = np.broadcast_to(knee, shape).copy()
    return hip, knee
