"""Gaits per mode and speed: what ``cpg-mj tune`` finds and ``evaluate --gaits`` runs.

A :class:`Gait` is everything a mode needs to run at one target speed: its leg mapping
(hip amplitude, knee lift, duty factor, hip shape), its gait frequency and a servo
stiffness scale. A :class:`GaitTable` holds one gait per (mode, speed) of one robot; it is
read from and written to ``gaits.toml``:

.. code-block:: toml

    robot = "quadruped"          # registry name or description file the gaits are for

    [[gait]]
    mode = "trot"                # a paper mode's name
    speed_mps = 0.4              # the target speed the gait is for
    frequency_hz = 2.2
    hip_amplitude = 0.3          # any mapping field left out: the robot's own mapping
    knee_lift = 0.35
    duty_factor = 0.65
    shape = "warped"
    stiffness_scale = 1.0        # hip and knee servo gains x this (default 1)

    [gait.found]                 # written by cpg-mj tune: what the search measured
    cot = 0.61                   # on the tuning seeds (never used to evaluate)
    ...

``cpg-mj tune`` writes the file; a file written by hand works the same way (only
``mode``, ``speed_mps`` and ``frequency_hz`` are required).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from cpg_mj.robots.legs import MAPPING_BOUNDS, SHAPES, LegMapping
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.sim.config import MAX_FREQUENCY_HZ
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError, ParameterError
from cpg_mj.util.validation import check_table, excerpt, number

MAX_STIFFNESS_SCALE = 4.0
"""Largest servo stiffness scale (4x the robot's gains)."""

MAX_GAITS = 10000
"""Most gaits one file may hold."""

GAIT_KEYS = ("mode", "speed_mps", "frequency_hz", "stiffness_scale", "found", *MAPPING_BOUNDS, "shape")
TOP_KEYS = ("robot", "gait", "tune")


class GaitsError(CpgMjError, ValueError):
    """A gaits file or a gait that cannot be used."""


@dataclasses.dataclass(frozen=True)
class Gait:
    """One mode's gait at one target speed.

    Attributes:
        mode: the mode's name.
        speed_mps: the target speed (m/s) the gait was tuned for.
        mapping: the leg mapping.
        frequency_hz: the gait frequency (Hz).
        stiffness_scale: hip and knee servo stiffness (kp) times this; damping (kv) times
            its square root, so the servos' damping ratio is kept.
        found: what the search measured (``cot``, ``speed_mps``, ...), or empty.
    """

    mode: str
    speed_mps: float
    mapping: LegMapping
    frequency_hz: float
    stiffness_scale: float = 1.0
    found: dict = dataclasses.field(default_factory=dict, compare=False)

    def __post_init__(self):
        if not isinstance(self.mode, str) or not self.mode:
            raise ParameterError(f"a gait's mode must be a mode name, got {excerpt(self.mode)}")
        object.__setattr__(self, "speed_mps", number(self.speed_mps, "speed_mps", gt=0, le=20))
        object.__setattr__(self, "frequency_hz", number(self.frequency_hz, "frequency_hz", gt=0,
                                                        le=MAX_FREQUENCY_HZ))
        object.__setattr__(self, "stiffness_scale", number(self.stiffness_scale, "stiffness_scale", gt=0,
                                                           le=MAX_STIFFNESS_SCALE))
        if not isinstance(self.mapping, LegMapping):
            raise ParameterError(f"a gait's mapping must be a LegMapping, got {type(self.mapping).__name__}")

    def as_dict(self) -> dict:
        """The ``[[gait]]`` table of this gait."""
        d = {"mode": self.mode, "speed_mps": self.speed_mps, "frequency_hz": self.frequency_hz,
             "hip_amplitude": self.mapping.hip_amplitude, "knee_lift": self.mapping.knee_lift,
             "duty_factor": self.mapping.duty_factor, "shape": self.mapping.shape,
             "stiffness_scale": self.stiffness_scale}
        if self.found:
            d["found"] = dict(self.found)
        return d


@dataclasses.dataclass(frozen=True)
class GaitTable:
    """The gaits of one robot: one per (mode, target speed).

    Attributes:
        robot: the robot's registry name or description file, as written in the file.
        gaits: the gaits, in file order.
        tune: the search's settings and provenance (``cpg-mj tune``), or empty.
    """

    robot: str
    gaits: tuple[Gait, ...]
    tune: dict = dataclasses.field(default_factory=dict, compare=False)

    def __post_init__(self):
        seen = set()
        for g in self.gaits:
            key = (g.mode, round(g.speed_mps, 9))
            if key in seen:
                raise GaitsError(f"gaits: mode {g.mode} at {g.speed_mps:g} m/s is given twice")
            seen.add(key)

    @property
    def speeds(self) -> tuple[float, ...]:
        return tuple(sorted({g.speed_mps for g in self.gaits}))

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(g.mode for g in self.gaits))

    def get(self, mode: str, speed_mps: float) -> Gait | None:
        """The gait of ``mode`` at ``speed_mps`` (to 1e-9 m/s), or None."""
        for g in self.gaits:
            if g.mode == mode and abs(g.speed_mps - speed_mps) < 1e-9:
                return g
        return None

    @property
    def tuning_seeds(self) -> tuple[int, ...]:
        """The seeds the search used (never to be used to evaluate its gaits)."""
        return tuple(int(s) for s in self.tune.get("seeds", ()))


def _gait_from(d: dict, i: int, default: LegMapping) -> Gait:
    where = f"gaits: gait {i + 1}"
    check_table(d, where, GAIT_KEYS, GaitsError)
    for k in ("mode", "speed_mps", "frequency_hz"):
        if k not in d:
            raise GaitsError(f"{where} needs {k!r}")
    for k in ("speed_mps", "frequency_hz", "stiffness_scale", *MAPPING_BOUNDS):
        if k in d and (isinstance(d[k], bool) or not isinstance(d[k], (int, float))):
            raise GaitsError(f"{where}: {k} must be a number, got {excerpt(d[k])}")
    if "shape" in d and d["shape"] not in SHAPES:
        raise GaitsError(f"{where}: shape must be one of {', '.join(SHAPES)}, got {excerpt(d['shape'])}")
    if "found" in d and not isinstance(d["found"], dict):
        raise GaitsError(f"{where}: found must be a table")
    try:
        mapping = dataclasses.replace(default, **{k: d[k] for k in (*MAPPING_BOUNDS, "shape") if k in d})
        return Gait(mode=d["mode"], speed_mps=d["speed_mps"], mapping=mapping, frequency_hz=d["frequency_hz"],
                    stiffness_scale=d.get("stiffness_scale", 1.0), found=dict(d.get("found", {})))
    except ParameterError as e:
        raise GaitsError(f"{where}: {e}") from None


def read_gaits(path, default_mapping: LegMapping | None = None) -> GaitTable:
    """Read a ``gaits.toml`` (see the module docstring).

    Args:
        path: the file.
        default_mapping: the mapping whose fields a gait leaves out (the robot's own;
            default ``LegMapping()``).

    Raises:
        GaitsError: one line: a missing or unreadable file, bad TOML, an unknown key, a
            value out of its bounds, a gait given twice.
    """
    data = io.read_toml(path, f"gaits file {path}", GaitsError)
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise GaitsError(f"gaits: unknown key {unknown[0]!r} at the top; known: {', '.join(TOP_KEYS)}")
    robot = data.get("robot")
    if not isinstance(robot, str) or not robot:
        raise GaitsError("gaits: the file needs robot = \"NAME\" (a registry name or a description file)")
    gaits = data.get("gait", [])
    if not isinstance(gaits, list) or not gaits:
        raise GaitsError("gaits: the file holds no [[gait]] table")
    if len(gaits) > MAX_GAITS:
        raise GaitsError(f"gaits: {len(gaits)} gaits, at most {MAX_GAITS}")
    tune = data.get("tune", {})
    if not isinstance(tune, dict):
        raise GaitsError("gaits: tune must be a table")
    default = LegMapping() if default_mapping is None else default_mapping
    return GaitTable(robot=robot, gaits=tuple(_gait_from(g, i, default) for i, g in enumerate(gaits)), tune=tune)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(d: dict) -> list[str]:
    return [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]


def gaits_text(table: GaitTable, header: str = "") -> str:
    """The ``gaits.toml`` text of ``table`` (numbers written exactly: they read back equal)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += [f"robot = {_toml_value(table.robot)}", ""]
    if table.tune:
        lines += ["[tune]", *_toml_table(table.tune)]
        for k, v in table.tune.items():
            if isinstance(v, dict):
                lines += ["", f"[tune.{k}]", *_toml_table(v)]
        lines.append("")
    for g in table.gaits:
        d = g.as_dict()
        lines += ["[[gait]]", *_toml_table(d)]
        if "found" in d:
            lines += ["[gait.found]", *_toml_table(d["found"])]
        lines.append("")
    return "\n".join(lines)


def write_gaits(path, table: GaitTable, header: str = "") -> Path:
    """Write ``table`` as ``gaits.toml`` (atomically)."""
    return io.write_text(path, gaits_text(table, header))


def check_robot(table: GaitTable, robot: RobotSpec, source: str = "gaits") -> None:
    """Refuse gaits written for another robot (by name: a description file's robot is
    named by its file)."""
    name = Path(table.robot).stem if table.robot.endswith(".toml") else table.robot
    if name != robot.name:
        raise GaitsError(f"{source}: the gaits are for robot {table.robot!r}, not {robot.name!r}")


def servo_model(robot: RobotSpec, scale: float, model: mujoco.MjModel | None = None) -> mujoco.MjModel:
    """The robot's model with every hip and knee servo's stiffness times ``scale`` and its
    damping times ``sqrt(scale)`` (position actuators: ``gainprm[0] = kp``, ``biasprm[1] =
    -kp``, ``biasprm[2] = -kv``)."""
    m = robot.load_model() if model is None else copy.copy(model)
    if scale == 1.0:
        return m
    layout = robot.layout
    ids = np.concatenate([layout.hip_ids, layout.knee_ids])
    m.actuator_gainprm[ids, 0] *= scale
    m.actuator_biasprm[ids, 1] *= scale
    m.actuator_biasprm[ids, 2] *= math.sqrt(scale)
    return m
