"""The configuration of a transitions study (:mod:`cpg_mj.studies.transitions`).

:class:`TransitionsConfig` holds every setting of ``cpg-mj transitions``: the physics run
(``sim``: robot, gait frequency, ``cpg.*``, ``mapping.*``) and the study's own fields,
whose dotted keys are ``transitions.<field>`` (:data:`TRANSITIONS_KEYS`; ``--set
transitions.phases=2``, a ``[transitions]`` table in ``--config FILE.toml``). Bounds are
the one table :data:`TRANSITIONS_BOUNDS`, used by ``__post_init__`` and by the command
line's flags alike.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.robots.registry import get_robot
from cpg_mj.selection import config
from cpg_mj.selection.config import MAX_SEEDS, resolve_modes
from cpg_mj.sim.config import MAX_BLEND_CYCLES, SimConfig
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number

LOCK_TOL_CYCLES = 0.05
"""A CPG or a leg is locked while its lag is within this many cycles of the intended one
(the tolerance of ``cpg-mj paper``'s Fig. 6 table)."""

STYLES = ("instant", "blend")
MAX_RUNS = 20000
"""Most simulations one transitions study may ask for (56 pairs x 3 seeds x 4 phases x 2
styles is 1344 plus the controls)."""

MAX_PHASES = 16
MAX_OBSERVED_S = 600.0
"""Longest stretch before or after the switch (s)."""

TRANSITIONS_BOUNDS = {
    "seeds": {"ge": 1, "le": MAX_SEEDS, "integer": True},
    "phases": {"ge": 1, "le": MAX_PHASES, "integer": True},
    "blend_cycles": {"gt": 0, "le": MAX_BLEND_CYCLES},
    "before_s": {"gt": 0, "le": MAX_OBSERVED_S},
    "after_s": {"gt": 0, "le": MAX_OBSERVED_S},
    "window_cycles": {"ge": 1, "le": 100},
    "safe_cycles": {"gt": 0, "le": 1000},
    "tol": {"gt": 0, "lt": 0.5},
    "band_margin": {"ge": 0, "lt": 0.5},
    "batch": {"ge": 1, "le": 4096, "integer": True},
}
"""Bounds of TransitionsConfig's numeric fields. ``before_s`` must also be at least the
ramp-in plus one gait cycle, and ``after_s`` at least two windows (checked against the
run's own settings in ``__post_init__``)."""


def _field(default, text: str, **meta):
    return dataclasses.field(default=default, metadata={"help": text, **meta})


@dataclasses.dataclass(frozen=True)
class TransitionsConfig:
    """A transitions study (every field is a setting ``transitions.<field>``).

    Attributes:
        sim: the physics settings (``seconds`` and ``switch_blend_cycles`` are set per
            style from the fields below; the rest is used as given).
        modes: the modes whose ordered pairs are switched (at least 2; names, flat
            matrices or TransitionMatrix objects; empty: the paper's 8).
        seeds: seeds 0 .. seeds - 1 per pair and phase.
        phases: number of switch phases, equally spaced over the gait cycle.
        blend_cycles: the smoothed style's blend (gait cycles).
        before_s: seconds from the start to the earliest switch (s), >= ramp_s + 1 cycle.
        after_s: seconds observed after the switch (s), >= 2 window_cycles.
        window_cycles: cycles after the switch over which energy and the speed dip are
            measured (and before it, the reference speed).
        safe_cycles: a pair is safe if every run relocks within this many cycles.
        tol: lock tolerance (cycles) where no control run gives the target mode's own
            steady band (``diagonal = False``, or a single control run).
        band_margin: the relock band is the target mode's own steady band (the largest
            3-cycle median error of its control runs) plus this margin (cycles).
        batch: simulations per :class:`mujoco.batch.Batch`.
        diagonal: also run each mode switched to itself (the control runs).
    """

    sim: SimConfig = SimConfig()
    modes: tuple[TransitionMatrix, ...] = _field((), "comma-separated modes", flag="modes",
                                                   default_text="the paper's 8")
    seeds: int = _field(3, "seeds per pair and phase", flag="seeds")
    phases: int = _field(4, "switch phases per pair, equally spaced over the gait cycle", flag="phases")
    blend_cycles: float = _field(0.5, "the smoothed style: blend c linearly over this many cycles", flag="blend")
    before_s: float = _field(4.0, "seconds before the switch, s", flag="before")
    after_s: float = _field(8.0, "seconds observed after the switch, s", flag="after")
    window_cycles: float = _field(4.0, "cycles of the energy and speed-dip windows")
    safe_cycles: float = _field(5.0, "a safe pair relocks within this many cycles in every run",
                                flag="safe-cycles")
    tol: float = _field(LOCK_TOL_CYCLES, "lock tolerance without control runs, cycles")
    band_margin: float = _field(0.01, "relock band: the target's own steady band plus this margin, cycles")
    batch: int = _field(192, "simulations per batch (results do not depend on it)")
    diagonal: bool = _field(True, "also run each mode switched to itself (the control runs)")

    def __post_init__(self):
        if not isinstance(self.sim, SimConfig):
            raise ParameterError(f"sim must be a SimConfig, got {type(self.sim).__name__}")
        if self.sim.mapping is None:  # record the mapping actually used
            object.__setattr__(self, "sim", dataclasses.replace(self.sim, mapping=get_robot(self.sim.robot).mapping))
        modes = resolve_modes(self.modes if self.modes else None, "transitions.modes")
        if len(modes) < 2:
            raise ParameterError(f"modes: a transition needs at least 2 modes, got {len(modes)}")
        if len({m.c for m in modes}) != len(modes):
            raise ParameterError("modes: a mode is given twice")
        object.__setattr__(self, "modes", modes)
        for name, bounds in TRANSITIONS_BOUNDS.items():
            object.__setattr__(self, name, number(getattr(self, name), name, **bounds))
        if not isinstance(self.diagonal, bool):
            raise ParameterError(f"diagonal must be true or false, got {self.diagonal!r}")
        cycle = 1.0 / self.sim.frequency_hz
        number(self.before_s, "before_s", ge=self.sim.ramp_s + cycle)
        number(self.after_s, "after_s", ge=2 * self.window_cycles * cycle)
        if self.n_runs > MAX_RUNS:
            raise ParameterError(f"this study needs {self.n_runs} simulations, at most {MAX_RUNS}: "
                                 "fewer modes, seeds or phases")
        self.style_config("blend")  # the SimConfig's own checks (network work, bounds)

    @property
    def pairs(self) -> list[tuple[TransitionMatrix, TransitionMatrix]]:
        """Ordered pairs (from, to), the diagonal included when :attr:`diagonal`."""
        return [(a, b) for a in self.modes for b in self.modes if self.diagonal or a.c != b.c]

    @property
    def n_runs(self) -> int:
        return len(self.pairs) * self.seeds * self.phases * len(STYLES)

    @property
    def phase_list(self) -> list[float]:
        return [k / self.phases for k in range(self.phases)]

    def style_config(self, style: str) -> SimConfig:
        """The SimConfig of one switch style (run length: before_s + 1 cycle + after_s)."""
        seconds = self.before_s + 1.0 / self.sim.frequency_hz + self.after_s
        blend = 0.0 if style == "instant" else self.blend_cycles
        return dataclasses.replace(self.sim, seconds=seconds, switch_blend_cycles=blend)

    def replace(self, **settings) -> "TransitionsConfig":
        """A copy with settings changed by dotted key (see :func:`transitions_config`)."""
        return transitions_config(settings, self)


TransitionConfig = TransitionsConfig
"""The former name of :class:`TransitionsConfig`."""

TRANSITIONS_KEYS = {**config.SIM_KEYS, **config.keys_of(TransitionsConfig, "transitions", "transitions.", {"sim"})}
"""The settings of a transitions study: the run's (:data:`cpg_mj.selection.config.SIM_KEYS`)
and ``transitions.<field>``."""


def transitions_config(settings: Mapping[str, Any], base: TransitionsConfig | None = None,
                       where: str = "") -> TransitionsConfig:
    """``base`` (default ``TransitionsConfig()``) with dotted settings applied.

    Raises:
        ConfigError: ``seconds`` or ``switch_blend_cycles``: the study sets them itself
            (``transitions.before_s``, ``after_s``, ``blend_cycles``); an unknown key.
    """
    for key in ("switch_blend_cycles", "seconds"):
        if key in settings:
            raise config.ConfigError(f"transitions sets {key} itself: use --blend, --before and --after "
                                     "(transitions.blend_cycles, before_s, after_s)")
    base = TransitionsConfig() if base is None else base
    return config.apply_study(base, settings, TRANSITIONS_KEYS, "transitions", where)
