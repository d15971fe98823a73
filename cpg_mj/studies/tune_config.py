"""The configuration of a gait search (:mod:`cpg_mj.studies.tune`).

:class:`TuneConfig` holds every setting of ``cpg-mj tune``: the physics run (``sim``:
robot, ``cpg.*``, the mapping's shape) and the search's own fields, whose dotted keys are
``tune.<field>`` (:data:`TUNE_KEYS`; ``--set tune.budget=96``, a ``[tune]`` table in
``--config FILE.toml``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.selection import config
from cpg_mj.selection.config import MAX_SEEDS, resolve_modes
from cpg_mj.sim.config import MAX_FREQUENCY_HZ, SimConfig
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number

PARAM_BOUNDS = {
    "hip_amplitude": (0.05, 0.6),
    "knee_lift": (0.05, 0.8),
    "duty_factor": (0.35, 0.9),
    "frequency_hz": (0.5, 5.0),
    "stiffness_scale": (0.3, 2.0),
}
"""What the search may change, and its box: hip amplitude and knee lift (rad), the duty
factor, the gait frequency (Hz) and the hip and knee servos' stiffness scale."""

DEFAULT_PARAMS = ("hip_amplitude", "knee_lift", "duty_factor", "frequency_hz")
MAX_EVALUATIONS = 100000
"""Most simulations one search may ask for (budget x seeds x modes x speeds)."""

TUNE_BOUNDS = {
    "budget": {"ge": 4, "le": 100000, "integer": True},
    "popsize": {"ge": 4, "le": 256, "integer": True},
    "seeds": {"ge": 1, "le": MAX_SEEDS, "integer": True},
    "seed_base": {"ge": 0, "le": 2**31 - 1, "integer": True},
    "speed_tol": {"gt": 0, "le": 1.0},
    "heading_max_deg": {"gt": 0, "le": 180},
    "slip_max": {"gt": 0, "le": 10},
    "run_s": {"gt": 0, "le": 120},
    "settle_s": {"ge": 0, "le": 60},
    "sigma0": {"gt": 0, "le": 1},
    "batch": {"ge": 1, "le": 4096, "integer": True},
    "seed": {"ge": 0, "le": 2**31 - 1, "integer": True},
    "duty_min": {"ge": PARAM_BOUNDS["duty_factor"][0], "lt": PARAM_BOUNDS["duty_factor"][1]},
}
"""Bounds of TuneConfig's numeric fields."""


def _field(default, text: str, **meta):
    return dataclasses.field(default=default, metadata={"help": text, **meta})


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """A gait search: for each mode and target speed, the gait of least cost of transport
    at that speed (every field is a setting ``tune.<field>``).

    Attributes:
        sim: the physics settings (``seconds`` is set from ``run_s``; ``frequency_hz`` is
            the pilot's frequency and the start of a search that does not tune it;
            ``mapping`` the starting gait, the robot's own by default).
        modes: the modes (names or matrices; empty: the paper's 8).
        speeds: target speeds (m/s).
        params: the gait parameters searched (:data:`PARAM_BOUNDS`); the others stay at
            the starting gait's values.
        budget: evaluations (candidate gaits, each on ``seeds`` seeds) per mode and speed.
        popsize: candidates per CMA-ES generation.
        seeds: seeds per candidate.
        seed_base: the candidates run on seeds ``seed_base .. seed_base + seeds - 1``;
            ``evaluate --gaits`` refuses to evaluate on them (no winner's curse).
        speed_tol: a gait is on speed when its mean speed is within this of the target (m/s).
        heading_max_deg: largest heading change over a run (deg): a mode that turns does
            not go where it is sent.
        slip_max: largest slip ratio (mean foot slip speed over body speed).
        run_s: seconds of each run.
        settle_s: seconds at the start excluded from the measures.
        sigma0: CMA-ES's initial step, as a fraction of each parameter's range.
        batch: simulations per :class:`mujoco.batch.Batch` (results do not depend on it).
        seed: seed of the search's own random numbers (one stream per mode and speed).
    """

    sim: SimConfig = SimConfig()
    modes: tuple[TransitionMatrix, ...] = _field((), "comma-separated modes", flag="modes",
                                                   default_text="the paper's 8")
    speeds: tuple[float, ...] = _field((0.2, 0.4, 0.6), "target speeds, m/s", flag="speeds")
    params: tuple[str, ...] = _field(DEFAULT_PARAMS, "gait parameters searched", flag="params")
    budget: int = _field(240, "evaluations per mode and speed", flag="budget")
    popsize: int = _field(8, "candidates per CMA-ES generation", flag="popsize")
    seeds: int = _field(2, "seeds per candidate", flag="seeds")
    seed_base: int = _field(1000, "first seed of the candidates' runs (never used to evaluate)")
    speed_tol: float = _field(0.02, "on speed: |mean speed - target| at most this, m/s")
    heading_max_deg: float = _field(20.0, "largest heading change over a run, deg")
    slip_max: float = _field(0.1, "largest slip ratio")
    run_s: float = _field(8.0, "seconds per run", flag="run-seconds")
    settle_s: float = _field(2.0, "seconds excluded at the start of each run")
    sigma0: float = _field(0.15, "initial CMA-ES step, fraction of each range")
    batch: int = _field(192, "simulations per batch (results do not depend on it)")
    seed: int = _field(0, "seed of the search's random numbers")
    duty_min: float = _field(PARAM_BOUNDS["duty_factor"][0], "lowest duty factor searched (0.75: walks only)")

    def __post_init__(self):
        if not isinstance(self.sim, SimConfig):
            raise ParameterError(f"sim must be a SimConfig, got {type(self.sim).__name__}")
        if self.sim.mapping is None:  # record the starting mapping actually used
            object.__setattr__(self, "sim", dataclasses.replace(self.sim, mapping=self.sim.robot.mapping))
        object.__setattr__(self, "modes", resolve_modes(self.modes if self.modes else None, "tune.modes"))
        for name, bounds in TUNE_BOUNDS.items():
            object.__setattr__(self, name, number(getattr(self, name), name, **bounds))
        speeds = tuple(number(v, "speeds", gt=0, le=20) for v in (self.speeds or ()))
        if not speeds or len(set(speeds)) != len(speeds):
            raise ParameterError("speeds: give one or more different target speeds (m/s)")
        object.__setattr__(self, "speeds", tuple(float(v) for v in speeds))
        params = tuple(self.params)
        bad = [p for p in params if p not in PARAM_BOUNDS]
        if bad or not params or len(set(params)) != len(params):
            raise ParameterError(f"params: choose among {', '.join(PARAM_BOUNDS)} (each once), got "
                                 f"{', '.join(map(str, params)) or 'none'}")
        object.__setattr__(self, "params", params)
        if self.settle_s + 1.0 / PARAM_BOUNDS["frequency_hz"][0] > self.run_s:
            raise ParameterError(f"run_s ({self.run_s:g} s) must exceed settle_s plus a cycle at the slowest "
                                 f"frequency ({self.settle_s + 1.0 / PARAM_BOUNDS['frequency_hz'][0]:g} s)")
        if self.budget < self.popsize:
            raise ParameterError(f"budget ({self.budget}) must be at least one generation (popsize {self.popsize})")
        if self.n_runs > MAX_EVALUATIONS:
            raise ParameterError(f"this search needs {self.n_runs} simulations, at most {MAX_EVALUATIONS}: "
                                 "a smaller budget, fewer seeds, modes or speeds")
        number(PARAM_BOUNDS["frequency_hz"][1], "frequency_hz", le=MAX_FREQUENCY_HZ)
        self.run_config()  # the SimConfig's own checks

    def box(self, param: str) -> tuple[float, float]:
        """The search box of one parameter (:data:`PARAM_BOUNDS`, the duty factor's lower
        end at :attr:`duty_min`)."""
        lo, hi = PARAM_BOUNDS[param]
        return (self.duty_min, hi) if param == "duty_factor" else (lo, hi)

    @property
    def generations(self) -> int:
        """CMA-ES generations per mode and speed: ``budget // popsize``."""
        return self.budget // self.popsize

    @property
    def n_runs(self) -> int:
        return self.generations * self.popsize * self.seeds * len(self.modes) * len(self.speeds)

    @property
    def seed_list(self) -> list[int]:
        return [self.seed_base + i for i in range(self.seeds)]

    def run_config(self) -> SimConfig:
        """The SimConfig of every candidate's run (``seconds = run_s``)."""
        return dataclasses.replace(self.sim, seconds=self.run_s)

    def replace(self, **settings) -> "TuneConfig":
        """A copy with settings changed by dotted key (see :func:`tune_config`)."""
        return tune_config(settings, self)


TUNE_KEYS = {**config.SIM_KEYS, **config.keys_of(TuneConfig, "tune", "tune.", {"sim"})}
"""The settings of a gait search: the run's and ``tune.<field>``."""


def tune_config(settings: Mapping[str, Any], base: TuneConfig | None = None, where: str = "") -> TuneConfig:
    """``base`` (default ``TuneConfig()``) with dotted settings applied.

    Raises:
        ConfigError: ``seconds``: the search sets it itself (``tune.run_s``); an unknown key.
    """
    if "seconds" in settings:
        raise config.ConfigError("tune sets seconds itself: use --run-seconds (tune.run_s)")
    base = TuneConfig() if base is None else base
    return config.apply_study(base, settings, TUNE_KEYS, "tune", where)
