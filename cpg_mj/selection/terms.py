"""The score terms, each bounded in [0, 1] and each written as a dm_control
``rewards.tolerance`` (stability: gaussian; energy and speed: reciprocal; gait: linear),
equal to the closed formulas in their docstrings (formulas in :mod:`cpg_mj.selection.scoring`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from dm_control.utils import rewards as _dmc_rewards

from cpg_mj.metrics.measures import FallRule, Metrics

TERMS = ("stability", "energy", "speed", "gait")
"""Names of the score terms, in report order."""

# --------------------------------------------------------------------------------------
# Reference constants

TILT_FREE_DEG = 2.0
"""RMS torso tilt (deg) with no stability penalty: the unavoidable wobble of a body
carried by stepping legs; below it modes are not told apart by noise."""

TILT_MARGIN_DEG = 18.0
"""Distance (deg) beyond TILT_FREE_DEG at which the tilt factor has fallen to
TILT_VALUE_AT_MARGIN: an RMS tilt of 20 deg is a torso rocking badly, well short of
the fall rule's 45.6 deg (torso_up 0.7) but not a gait to choose."""

TILT_VALUE_AT_MARGIN = 0.1
"""Tilt factor at TILT_FREE_DEG + TILT_MARGIN_DEG (as dm_control's ``tolerance``)."""

UP_FLOOR = FallRule().min_up
"""min torso_up at which the uprightness factor reaches 0: the fall rule's threshold
(0.7), so a torso that came close to falling scores close to 0."""

COT_REF = 1.0
"""Cost of transport (dimensionless) at which the energy term is 0.5. Mechanical COT of
small legged robots spans roughly 0.3 (good) to 3 (poor); animals reach 0.2-0.5. With
the reference at 1 the term separates modes across that range: COT 0.3 -> 0.77,
1 -> 0.5, 3 -> 0.25."""

SPEED_REF_MPS = 0.25
"""Forward speed (m/s) at which the speed term is 0.5: about what a Go1-sized testbed
robot (legs ~0.2 + 0.2 m, hip swing ~0.4 rad) reaches at a 2 Hz gait, a step of
~0.12 m per cycle; Froude ~0.02 at a 0.3 m hip height, a slow walk."""

GAIT_ERROR_ZERO_CYCLES = 0.25
"""Phase error (cycles) at which the gait term reaches 0: a quarter cycle is the spacing
of the paper's four target signals (x_R, -tau dx_R, -x_R, tau dx_R), so a leg that far
off follows another target: the body is in a different gait than the mode intends."""

DEFAULT_WEIGHTS_PATH = Path(__file__).resolve().parent.parent / "data" / "weights_default.toml"
"""The default weights as a TOML file; equal to ``Weights()``."""


# --------------------------------------------------------------------------------------
# Terms


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float, np.number)) and math.isfinite(x) for x in xs)


def tolerance(x: float, bound: float, margin: float, value_at_margin: float = 0.1) -> float:
    """Gaussian tolerance in [0, 1]: 1 for ``x <= bound``, else
    ``exp(-0.5 * (d * s)^2)`` with ``d = (x - bound) / margin`` and
    ``s = sqrt(-2 ln value_at_margin)``, so ``value_at_margin`` at ``x = bound + margin``.
    NaN -> 0.

    This is dm_control's ``rewards.tolerance(x, bounds=(-inf, bound), margin,
    sigmoid="gaussian", value_at_margin)`` (the suite's reward shaping), used as is.
    """
    if math.isnan(x):
        return 0.0
    with np.errstate(over="ignore"):  # far outside the bound the Gaussian underflows to 0
        return float(_dmc_rewards.tolerance(x, bounds=(-math.inf, bound), margin=margin, sigmoid="gaussian",
                                            value_at_margin=value_at_margin))


def stability_term(roll_rms_deg: float, pitch_rms_deg: float, min_torso_up: float) -> float:
    """Stability in [0, 1]: a steady torso that never came near falling.

    ``tilt = sqrt(roll_rms^2 + pitch_rms^2)`` (deg) and

    ``stability = tolerance(tilt, TILT_FREE_DEG, TILT_MARGIN_DEG, TILT_VALUE_AT_MARGIN)
    * clip((min_torso_up - UP_FLOOR) / (1 - UP_FLOOR), 0, 1)``

    1 for a level torso (tilt <= 2 deg, always upright); 0.1 of the uprightness factor
    at 20 deg RMS tilt; 0 if the torso ever tilted to the fall threshold. NaN -> 0.
    """
    if any(math.isnan(x) for x in (roll_rms_deg, pitch_rms_deg, min_torso_up)):
        return 0.0
    tilt = math.hypot(roll_rms_deg, pitch_rms_deg)
    s_tilt = tolerance(tilt, TILT_FREE_DEG, TILT_MARGIN_DEG, TILT_VALUE_AT_MARGIN)
    s_up = min(max((min_torso_up - UP_FLOOR) / (1.0 - UP_FLOOR), 0.0), 1.0)
    return float(s_tilt * s_up)


def energy_term(cot: float) -> float:
    """Energy in [0, 1] from the cost of transport: ``1 / (1 + max(COT, 0) / COT_REF)``.

    1 at COT 0, 0.5 at COT_REF, -> 0 as COT grows; ``inf`` (not advancing) or NaN -> 0.
    Written as ``rewards.tolerance(COT, bounds=(-inf, 0), margin=COT_REF,
    sigmoid="reciprocal", value_at_margin=0.5)``: the reciprocal sigmoid is
    ``1 / (d (1 / value_at_margin - 1) + 1)`` with ``d = COT / margin``, the formula above.
    """
    if not _finite(cot):
        return 0.0
    return float(_dmc_rewards.tolerance(float(cot), bounds=(-math.inf, 0.0), margin=COT_REF, sigmoid="reciprocal",
                                        value_at_margin=0.5))


def speed_term(forward_speed_mps: float, advancing: bool = True) -> float:
    """Speed in [0, 1]: ``v / (v + SPEED_REF_MPS)`` for ``v > 0``, saturating towards 1.

    0 if the run is not advancing, ``v <= 0`` (standing or walking backwards) or NaN;
    0.5 at SPEED_REF_MPS, 0.8 at 4 x SPEED_REF_MPS. Written as a tolerance of the *pace*
    ``1 / v`` (s/m), which is the same function: ``rewards.tolerance(1 / v, bounds=(-inf,
    0), margin=1 / SPEED_REF_MPS, sigmoid="reciprocal", value_at_margin=0.5)`` is
    ``1 / (1 + SPEED_REF_MPS / v) = v / (v + SPEED_REF_MPS)`` (equal to within rounding,
    a few 1e-16; a pace of 0, ``v = inf``, is inside the bounds: 1).
    """
    v = forward_speed_mps
    if not advancing or math.isnan(v) or v <= 0:
        return 0.0
    pace = 1.0 / v
    return float(_dmc_rewards.tolerance(pace, bounds=(-math.inf, 0.0), margin=1.0 / SPEED_REF_MPS,
                                        sigmoid="reciprocal", value_at_margin=0.5))


def gait_term(footfall_error_cycles: float) -> float:
    """Gait fidelity in [0, 1]: ``clip(1 - err / GAIT_ERROR_ZERO_CYCLES, 0, 1)``.

    ``err`` is the largest circular error (cycles) of a foot's touchdown lag behind LF's
    against the mode's intended lag (:mod:`cpg_mj.metrics.footfalls`): what the feet
    did, not how well the hip servos tracked the network (a "walk" whose feet trot scores
    0 however well its hips follow walk phases). 1 at zero error, 0 at >= 0.25 cycles.
    NaN (a foot without touchdowns to measure) -> 0.
    Written as ``rewards.tolerance(err, bounds=(-inf, 0), margin=GAIT_ERROR_ZERO_CYCLES,
    sigmoid="linear", value_at_margin=0)``: the linear sigmoid is ``1 - d`` for ``d < 1``
    (``d = err / margin``), else 0, the formula above.
    """
    e = footfall_error_cycles
    if math.isnan(e):
        return 0.0
    with np.errstate(over="ignore"):  # a huge error over the margin overflows to inf: 0, as it should
        return float(_dmc_rewards.tolerance(float(e), bounds=(-math.inf, 0.0), margin=GAIT_ERROR_ZERO_CYCLES,
                                            sigmoid="linear", value_at_margin=0.0))


def terms(m: Metrics) -> dict[str, float]:
    """All score terms of one run's metrics, in :data:`TERMS` order."""
    return {
        "stability": stability_term(m.roll_rms_deg, m.pitch_rms_deg, m.min_torso_up),
        "energy": energy_term(m.cot),
        "speed": speed_term(m.forward_speed_mps, m.advancing),
        "gait": gait_term(m.footfall_error_cycles),
    }


