"""Sweep grids: parse a grid file, resolve and hash every point (see :mod:`cpg_mj.scale.sweep`).

A grid file's ``[fixed]`` and ``[sweep]`` tables hold settings by the configuration's
dotted keys (:data:`cpg_mj.selection.config.KEYS`), applied with :func:`cpg_mj.selection.config.apply`, so the
dataclasses' own validation and bounds hold for every point. The whole grid is checked
before any work; a point's hash is the SHA-256 of its configuration dictionary
(:func:`cpg_mj.output.provenance.config_dict`, the manifest's too) and its environment
(versions, the robot's model files).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
from typing import Any

import mujoco

from cpg_mj.output.provenance import config_dict, model_hashes
from cpg_mj.robots.registry import get_robot
from cpg_mj.selection.config import KEYS, ConfigError, EvalConfig, Key, apply, check_value, flatten, unknown_key
from cpg_mj.sim.backends import check_run
from cpg_mj.sim.memory import check_recording_memory
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.version import VERSION as __version__

HASH_LEN = 16
MAX_POINTS = 2000
"""Most points in one grid (each every mode x seeds runs): a typo like 3000 x 3000 is refused."""


class GridError(CpgMjError, ValueError):
    """A grid file is malformed, names an unknown parameter or holds an invalid value."""


@dataclasses.dataclass(frozen=True)
class Point:
    """One grid point: its swept values, resolved configuration and hash."""

    index: int
    values: dict[str, Any]
    config: Any  # EvalConfig
    config_json: dict
    hash: str


@dataclasses.dataclass(frozen=True)
class Grid:
    """A validated grid: fixed settings, swept lists (file order) and every point."""

    path: Path
    text: str
    fixed: dict[str, Any]
    swept: dict[str, list]
    points: tuple[Point, ...]


def format_value(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


def _flatten(table: dict, prefix: str, where: str, out: dict) -> dict:
    try:
        return flatten(table, where, prefix, out)
    except ConfigError as e:
        raise GridError(str(e)) from None


def _check_value(params, key: str, v, where: str) -> None:
    """Kind checks the dataclasses do not make (see :func:`cpg_mj.selection.config.check_value`)."""
    try:
        check_value(key, v, where)
    except ConfigError as e:
        raise GridError(str(e)) from None


def _unknown(params, key: str, where: str) -> GridError:
    return GridError(str(unknown_key(key, where)))


def parameters() -> dict[str, Key]:
    """Every parameter a grid file may set, by its key: the configuration's keys."""
    return KEYS


def resolve(settings: dict[str, Any], params=None) -> EvalConfig:
    """The :class:`~cpg_mj.selection.config.EvalConfig` of one point's settings (validated)."""
    return apply(None, settings)


def config_json(cfg) -> dict:
    """The resolved configuration that identifies a point (the manifest's ``config``)."""
    return config_dict(cfg)


def environment(robot) -> dict:
    """What else a point's results depend on: versions and the robot's model files
    (``robot``: the point's RobotSpec)."""
    return {"cpg_mj": __version__, "mujoco": mujoco.__version__, "model_files": model_hashes(robot)}


def point_hash(cfg_json: dict, env: dict) -> str:
    """SHA-256 (first :data:`HASH_LEN` hex digits) of a point's configuration and environment."""
    text = json.dumps({"config": cfg_json, "env": env}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_LEN]


def parse_grid(data: dict, where: str = "grid", path: Path | None = None, text: str = "",
               base: dict | None = None) -> Grid:
    """Validate a parsed grid file and resolve every point (see :mod:`cpg_mj.scale.sweep`).

    ``base`` holds settings from the command line (``--config``, ``--set``): they apply to
    every point, over the file's ``[fixed]``; a swept key cannot be set there.
    """
    params = parameters()
    for k, v in data.items():
        if k not in ("fixed", "sweep"):
            raise GridError(f"{where}: unknown table or key {k!r} (a grid file has [fixed] and [sweep])")
        if not isinstance(v, dict):
            raise GridError(f"{where}: {k} must be a table ([{k}]), got {io.excerpt(v)}")
    fixed = _flatten(data.get("fixed", {}), "", where, {})
    swept = _flatten(data.get("sweep", {}), "", where, {})
    for key, v in (base or {}).items():
        if key in swept:
            raise GridError(f"{where}: {key} is swept in [sweep] and also set on the command line")
        fixed[key] = v
    for key, v in fixed.items():
        if key not in params:
            raise _unknown(params, key, f"{where}: [fixed]")
        _check_value(params, key, v, f"{where}: [fixed]")
    if not swept:
        raise GridError(f"{where}: [sweep] holds no parameter; give at least one list of values")
    size = math.prod(len(vs) if isinstance(vs, list) else 1 for vs in swept.values())
    if size > MAX_POINTS:
        shape = " x ".join(str(len(vs)) if isinstance(vs, list) else "1" for vs in swept.values())
        raise GridError(f"{where}: the grid has {size} points ({shape}); at most {MAX_POINTS} "
                        f"(each point is every mode x seeds simulations): split it into several sweeps")
    for key, vs in swept.items():
        if key not in params:
            raise _unknown(params, key, f"{where}: [sweep]")
        if key in fixed:
            raise GridError(f"{where}: {key} is both in [fixed] and in [sweep]")
        if not isinstance(vs, list):
            raise GridError(f"{where}: [sweep] {key} must be a list of values, got {io.excerpt(vs)}")
        if not vs:
            raise GridError(f"{where}: [sweep] {key} is an empty list")
        seen = set()
        for v in vs:
            _check_value(params, key, v, f"{where}: [sweep]")
            tag = json.dumps(v)
            if tag in seen:
                raise GridError(f"{where}: [sweep] {key} repeats the value {format_value(v)}")
            seen.add(tag)
    keys = list(swept)
    points, hashes, planned = [], {}, set()
    combos = list(itertools.product(*swept.values()))
    for i, combo in enumerate(combos):
        values = dict(zip(keys, combo))
        ctx = ", ".join(f"{k} = {format_value(v)}" for k, v in values.items())
        try:
            cfg = resolve({**fixed, **values}, params)
            cfg.sim.network_params()  # the per-point check the simulation makes (RK4 steps)
            _check_memory(cfg)  # before any point runs
            plan_key = (cfg.sim.robot_name, cfg.sim.control_hz)
            if plan_key not in planned:  # what only the simulation's planning checks
                _check_plan(cfg)
                planned.add(plan_key)
        except CpgMjError as e:
            msg = " ".join(str(e).split())
            raise GridError(f"{where}: point {i + 1} of {len(combos)} ({ctx}): {msg}") from None
        cj = config_json(cfg)
        h = point_hash(cj, environment(cfg.sim.robot))
        if h in hashes:
            raise GridError(f"{where}: points {hashes[h] + 1} and {i + 1} resolve to the same configuration ({ctx})")
        hashes[h] = i
        points.append(Point(i, values, cfg, cj, h))
    return Grid(path or Path(where), text, fixed, swept, tuple(points))


def _check_plan(cfg) -> None:
    check_run(cfg.sim)


def _check_memory(cfg) -> None:
    """A point's recordings (every mode x seed of its evaluation) must fit in memory."""
    check_recording_memory(len(cfg.modes) * cfg.seeds, cfg.sim.steps, get_robot(cfg.sim.robot).load_model())


def load_grid(path: str | os.PathLike, base: dict | None = None) -> Grid:
    """Read and validate a grid file; raises :class:`GridError` (one line) if it is bad.

    ``base``: settings from the command line applied to every point (see :func:`parse_grid`).
    """
    p = Path(path)
    where = f"grid file {p}"
    data, text = io.read_toml_text(p, where, GridError)
    try:
        return parse_grid(data, where, p, text, base=base)
    except GridError as e:
        raise GridError(io.shorten(e, 600)) from None
