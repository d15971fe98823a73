"""The public entry points: evaluate a robot in one call, simulate one run.

>>> import cpg_mj
>>> r = cpg_mj.evaluate(seconds=5, seeds=1)        # doctest: +SKIP
>>> r.selected, r.table[0]["forward_speed_mps"]    # doctest: +SKIP

The command line (:mod:`cpg_mj.cli`) is a thin layer over these functions and
:func:`cpg_mj.studies.report.write_run`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

from cpg_mj.network.modes import TransitionMatrix, parse_mode
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.robots.legs import LegMapping
from cpg_mj.selection import config as _config
from cpg_mj.selection.config import EvalConfig
from cpg_mj.selection.scoring import Weights
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.recording import Recording
from cpg_mj.sim.simulation import simulate as _simulate
from cpg_mj.studies.evaluate import run_evaluation
from cpg_mj.studies.gaits import GaitTable, read_gaits
from cpg_mj.studies.matched import MIN_SEEDS, MatchedConfig, run_matched
from cpg_mj.studies.tune import run_tune
from cpg_mj.studies.tune_config import TuneConfig, tune_config
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.io import excerpt

_WHOLE = (CPGParams, LegMapping, Weights)
MAX_SEED = 2**63 - 1
"""Largest seed (a signed 64-bit integer, as on the command line)."""
MAX_NTHREAD = 1024


def _check_nthread(nthread) -> int:
    if isinstance(nthread, bool) or not isinstance(nthread, int) or not 0 <= nthread <= MAX_NTHREAD:
        raise ParameterError(f"nthread must be an integer in [0, {MAX_NTHREAD}] (0: all cores), "
                             f"got {excerpt(nthread)}")
    return nthread


def _check_config(config, cls):
    if config is not None and not isinstance(config, cls):
        raise ParameterError(f"config must be None or of type {cls.__name__}, got {type(config).__name__} "
                             f"{excerpt(config)}")
    return config


def _check_seeds(seeds) -> list[int]:
    seeds = [seeds] if isinstance(seeds, int) and not isinstance(seeds, bool) else seeds
    try:
        seeds = list(seeds)
    except TypeError:
        raise ParameterError(f"seeds must be an integer or a list of integers, got {excerpt(seeds)}") from None
    if not seeds:
        raise ParameterError("seeds must name at least one seed")
    for x in seeds:
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= MAX_SEED:
            raise ParameterError(f"each seed must be an integer in [0, 2^63 - 1], got {excerpt(x)}")
    return seeds


def _settings(overrides: Mapping) -> dict:
    """Keyword overrides as dotted settings: ``cpg={"A": 0.6}`` -> ``cpg.A``; dataclass
    objects (``cpg=CPGParams(...)``) are kept whole; ``cpg_A`` is not a key."""
    out = {}
    for k, v in overrides.items():
        if isinstance(v, Mapping):
            out.update(_config.flatten(v, prefix=k + "."))
        else:
            out[k] = v
    return out


def make_config(robot=None, *, modes=None, seeds=None, config: EvalConfig | None = None,
                **overrides) -> EvalConfig:
    """The :class:`EvalConfig` that :func:`evaluate` runs (same arguments), without running it."""
    _check_config(config, EvalConfig)
    settings = {}
    if robot is not None:
        settings["robot"] = robot
    if seeds is not None:
        settings["seeds"] = seeds
    settings.update(_settings(overrides))
    if modes is not None and "constraints" in settings:
        raise _config.ConfigError("give modes or constraints, not both")
    cfg = _config.apply(config, settings)
    if modes is not None:
        cfg = dataclasses.replace(cfg, modes=_config.resolve_modes(modes))
    return cfg


def evaluate(robot=None, *, modes=None, seeds=None, config: EvalConfig | None = None,
             nthread: int = 0, progress: bool = False, gaits=None, speeds=None, **overrides):
    """Run, measure, score and rank modes on a robot; writes nothing.

    With ``gaits`` (a ``gaits.toml`` path or a :class:`~cpg_mj.studies.gaits.GaitTable`)
    the modes are compared at matched speeds instead, each with its own gait
    (:func:`cpg_mj.studies.matched.run_matched`; ``speeds``: the speeds, default every
    speed of the gaits; ``seeds``: fresh seeds ``0 .. seeds - 1``, at least 5, default 5),
    and the result is that function's dictionary (``write_matched`` writes its folder).

    Args:
        robot: a registry name (``"quadruped"``, ``"dmc-quadruped"``), a robot description
            file path, or a :class:`~cpg_mj.robots.spec.RobotSpec`. Default: the config's robot,
            else ``"quadruped"``.
        modes: mode names (``["walk", "trot"]``), flat matrices, TransitionMatrix
            objects, a constraints file path, or a list of constraint objects. Default:
            the config's modes, else the paper's 8.
        seeds: seeds per mode (seeds ``0 .. seeds - 1``). Default: the config's, else 3.
        config: an :class:`EvalConfig` to start from (default ``EvalConfig()``).
        nthread: batch threads (0: all cores); the numbers do not depend on it.
        progress: show a progress bar on a terminal.
        **overrides: any setting of :data:`cpg_mj.selection.config.KEYS` by name, e.g.
            ``seconds=5``, ``frequency_hz=2.5``, ``cpg={"A": 0.6}``,
            ``mapping={"knee_lift": 0.5}``, or whole objects ``cpg=CPGParams(...)``,
            ``weights=Weights(...)``.

    Returns:
        :class:`~cpg_mj.selection.evaluation.Results`: ``table`` (rows as in ``scores.json``),
        ``selected``, ``pareto``, ``recordings[mode][seed]``, ``metrics[mode][seed]``.

    Raises:
        CpgMjError: a bad setting (one line naming it).
    """
    _check_nthread(nthread)
    if gaits is not None:
        return _matched(robot, modes, seeds, config, nthread, gaits, speeds, overrides)
    if speeds is not None:
        raise ParameterError("speeds compares modes at matched speeds: give gaits too (cpg_mj.tune makes them)")
    cfg = make_config(robot, modes=modes, seeds=seeds, config=config, **overrides)
    return run_evaluation(cfg, progress=progress, nthread=nthread)


def _matched(robot, modes, seeds, config, nthread, gaits, speeds, overrides) -> dict:
    cfg = make_config(robot, config=config, **overrides)
    table = gaits if isinstance(gaits, GaitTable) else read_gaits(gaits, cfg.sim.robot.mapping)
    mc = MatchedConfig(sim=cfg.sim, gaits=table, speeds=tuple(speeds or ()), modes=tuple(modes or ()),
                       seeds=MIN_SEEDS if seeds is None else seeds)
    return run_matched(mc, nthread=nthread)


def tune(robot=None, *, config: TuneConfig | None = None, nthread: int = 0, **settings) -> dict:
    """Search each mode's gait of least CoT at each target speed (``cpg-mj tune``).

    Args:
        robot: as for :func:`evaluate`.
        config: a :class:`~cpg_mj.studies.tune_config.TuneConfig` to start from.
        **settings: its fields by name (``speeds=(0.2, 0.4)``, ``modes=["walk"]``,
            ``budget=96``, ``seeds=2``, ``params=("frequency_hz",)``) or any run setting
            (``frequency_hz``, ``mapping={"shape": "sine"}``).

    Returns:
        :func:`cpg_mj.studies.tune.run_tune`'s dictionary: ``gaits`` (a GaitTable: write it
        with :func:`cpg_mj.studies.gaits.write_gaits`), ``searches`` (every evaluation).
    """
    _check_config(config, TuneConfig)
    _check_nthread(nthread)
    own = {f.name for f in dataclasses.fields(TuneConfig)} - {"sim"}
    flat = {} if robot is None else {"robot": robot}
    for k, v in _settings(settings).items():
        flat[f"tune.{k}" if k in own else k] = v
    return run_tune(tune_config(flat, config), nthread=nthread)


def simulate(robot=None, mode="trot", *, seeds: Sequence[int] | int = (0,), config: SimConfig | None = None,
             batched: bool = True, nthread: int = 0, **overrides) -> list[Recording]:
    """Drive a robot with the network in one mode or schedule; one Recording per seed.

    Args:
        robot: as for :func:`evaluate` (default: the config's, else ``"quadruped"``).
        mode: a mode name, a literal matrix, a :class:`TransitionMatrix`, a schedule string
            (``"0:bound,1500:mode4,2000:trot"``, steps at the control rate) or a
            :class:`~cpg_mj.network.schedule.Schedule`.
        seeds: the seeds (one simulation each), or a single seed.
        config: a :class:`SimConfig` to start from.
        batched, nthread: run in one :class:`mujoco.batch.Batch` (default) or a loop.
        **overrides: settings of the run, ``cpg`` and ``mapping`` (as for :func:`evaluate`).
    """
    _check_config(config, SimConfig)
    _check_nthread(nthread)
    seeds = _check_seeds(seeds)
    settings = {} if robot is None else {"robot": robot}
    settings.update(_settings(overrides))
    sim = _config.apply_sim(config, settings)
    if isinstance(mode, (TransitionMatrix, Schedule)):
        sched = mode
    elif isinstance(mode, str) and ":" in mode and not mode.lstrip().startswith("["):
        sched = parse_schedule(mode)
    else:
        sched = parse_mode(mode) if isinstance(mode, str) else TransitionMatrix.from_flat(mode)
    return _simulate(sim, [sched] * len(seeds), seeds, batched=batched, nthread=nthread)
