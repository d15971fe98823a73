"""Parameters of the CPG network (paper, sections 2 and 5), validated.

Defaults are the paper's Fig. 6 values: ``A = 0.5``, ``B = 1``, ``eps = 0.2``, ``k = 1``
and the initial values ``x_R = 0.1, x_1 = 0.1, x_2 = -0.5, x_3 = 0.3, x_4 = 0.7`` and
``dx_R = 0.1, dx_1 = 0.1, dx_2 = 0.3, dx_3 = 0.3, dx_4 = 0.2``. Time is the network's own
dimensionless time; a step is one fixed RK4 step of ``dt``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import choice, excerpt, number

DEAD_ZONES = ("none", "symmetric", "upper", "soft")
"""Readings of the paper's sentence "the value of b_i omitted 0.3 or less" (section 5).

- ``none``: no dead zone in the dynamics; the sentence only describes the plot.
- ``symmetric``: ``b_i = 0`` where ``|b_i| <= w``.
- ``upper``: ``b_i = 0`` where ``b_i <= w`` (only values above the plotted line act).
- ``soft``: ``b_i -> sign(b_i) max(|b_i| - w, 0)`` (a continuous symmetric dead zone).
"""

DEFAULT_DEAD_ZONE = "upper"
"""The reading the defaults use; README section "The dead zone" gives the measurement."""

MAX_CPGS = 8
"""Most CPGs in one network (the constraints enumeration goes up to n = 8)."""

_PREFIX = "cpg."
"""Dotted name of the network's parameters in the configuration (``cpg.A``)."""

CPG_BOUNDS = {
    "A": {"gt": 0},
    "B": {"gt": 0},
    "eps": {"ge": 0},
    "k": {"ge": 0},
    "dt": {"gt": 0},
    "dead_zone_width": {"ge": 0},
    "tau": {"gt": 0},
}
"""Bounds of the network's numeric parameters (``tau`` may also be None). There is no upper bound: a huge value is a
legitimate experiment whose network diverges, and that is reported as a failure with its
step (the simulation's network-work bound refuses only what would take too long)."""

PAPER_RG_INIT = (0.1, 0.1)
PAPER_CPG_INIT = ((0.1, 0.1), (-0.5, 0.3), (0.3, 0.3), (0.7, 0.2))


def finite_number(name: str, value) -> float:
    """``value`` as a finite float, else a ParameterError naming ``name`` (bools refused)."""
    return number(value, name)


@dataclasses.dataclass(frozen=True)
class CPGParams:
    """Parameters of one CPG network.

    Attributes:
        A: amplitude parameter; the limit cycle's amplitude is 2A (eq. 1). > 0.
        B: natural frequency (rad per unit time); period 2 pi / B (eq. 1, 2). > 0.
        eps: nonlinearity coefficient (eq. 1). >= 0.
        k: phase-control gain, ``b_i = k (x_i - X_i)`` (eq. 3). >= 0.
        dt: RK4 step, network time units. > 0.
        dead_zone: reading of the b_i dead zone, one of :data:`DEAD_ZONES`.
        dead_zone_width: the threshold w (the paper's 0.3). >= 0.
        tau: eq. (6)'s scale of dx_R/dt; ``None`` measures it from the rhythm
            generator's own limit cycle as the paper does (``2A / max dx_R/dt``). > 0.
        rg_init: initial ``(x_R, dx_R/dt)``; not ``(0, 0)``, an equilibrium that never
            oscillates.
        cpg_init: initial ``(x_i, dx_i/dt)`` per CPG; its length fixes n unless a
            caller passes an explicit initial state. No pair may be ``(0, 0)``: the
            acceleration of CPG_i is ``-(B + b_i)^2 x_i`` there, 0 whatever ``b_i``, so
            it would stay at rest for ever.
    """

    A: float = dataclasses.field(default=0.5, metadata={"help": "amplitude parameter, output 2A"})
    B: float = dataclasses.field(default=1.0, metadata={"help": "natural frequency"})
    eps: float = dataclasses.field(default=0.2, metadata={"help": "nonlinearity coefficient"})
    k: float = dataclasses.field(default=1.0, metadata={"help": "phase-control gain"})
    dt: float = dataclasses.field(default=0.1, metadata={"help": "RK4 step, network time"})
    dead_zone: str = dataclasses.field(default=DEFAULT_DEAD_ZONE, metadata={"help": "b_i dead-zone reading",
                                                                           "choices": DEAD_ZONES})
    dead_zone_width: float = dataclasses.field(default=0.3, metadata={"help": "dead-zone threshold"})
    tau: Optional[float] = dataclasses.field(default=None, metadata={
        "help": "fix tau instead of measuring it (eq. 6)", "default_text": "measured"})
    rg_init: tuple[float, float] = PAPER_RG_INIT
    cpg_init: tuple[tuple[float, float], ...] = PAPER_CPG_INIT

    def __post_init__(self):
        for name, bounds in CPG_BOUNDS.items():
            if name == "tau" and self.tau is None:
                continue
            object.__setattr__(self, name, number(getattr(self, name), _PREFIX + name, **bounds))
        choice(self.dead_zone, _PREFIX + "dead_zone", DEAD_ZONES)
        rg = self._pair("rg_init", self.rg_init)
        if rg == (0.0, 0.0):
            raise ParameterError(
                "rg_init (x_R, dx_R) = (0, 0) is an equilibrium of the rhythm generator: "
                "it never oscillates; start it anywhere else, e.g. the paper's (0.1, 0.1)"
            )
        object.__setattr__(self, "rg_init", rg)
        try:
            rows = tuple(self.cpg_init)
        except TypeError:
            raise ParameterError(f"cpg.cpg_init must be a list of (x, dx) pairs, got {excerpt(self.cpg_init)}") from None
        if not 1 <= len(rows) <= MAX_CPGS:
            raise ParameterError(f"cpg.cpg_init must hold 1 to {MAX_CPGS} (x, dx) pairs, got {len(rows)}")
        pairs = tuple(self._pair(f"cpg_init[{i}]", r) for i, r in enumerate(rows))
        for i, pair in enumerate(pairs):
            if pair == (0.0, 0.0):
                raise ParameterError(
                    f"cpg_init[{i}] (x_{i + 1}, dx_{i + 1}) = (0, 0) is an equilibrium of "
                    f"CPG{i + 1} (x'' = 0 there whatever b_i is): it never oscillates"
                )
        object.__setattr__(self, "cpg_init", pairs)

    @staticmethod
    def _pair(name, value) -> tuple[float, float]:
        try:
            a, b = value
        except (TypeError, ValueError):
            raise ParameterError(f"{_PREFIX}{name} must be a pair (x, dx), got {excerpt(value)}") from None
        return (number(a, f"{_PREFIX}{name}[0]"), number(b, f"{_PREFIX}{name}[1]"))

    @property
    def n(self) -> int:
        """Number of CPGs implied by ``cpg_init``."""
        return len(self.cpg_init)

    @property
    def period(self) -> float:
        """Nominal period 2 pi / B of the oscillators (network time units)."""
        return 2 * math.pi / self.B

    def replace(self, **changes) -> "CPGParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
