"""The configuration of a drive (:mod:`cpg_mj.studies.drive`), and its speed command.

:class:`DriveConfig` holds every setting of ``cpg-mj drive``: the physics run (``sim``:
robot, ``cpg.*``, ``mapping.*``, ...), the speed command and the selector's and the
baselines' settings, whose dotted keys are ``drive.<field>`` (:data:`DRIVE_KEYS`; ``--set
drive.dwell_s=1``, a ``[drive]`` table in ``--config FILE.toml``, where a top-level
``command = "..."`` is ``drive.command`` too). Bounds are the one table
:data:`DRIVE_BOUNDS`, used by ``__post_init__`` and by the command line's flags alike.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from typing import Any, Mapping

import numpy as np

from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.selection import config
from cpg_mj.selection.config import MAX_SEEDS, parse_number, resolve_modes
from cpg_mj.sim.config import MAX_BLEND_CYCLES, SIM_BOUNDS, SimConfig
from cpg_mj.studies.terrain import GROUNDS
from cpg_mj.util.errors import CpgMjError, ParameterError
from cpg_mj.util.validation import excerpt, number

DEFAULT_COMMAND = "0:0.1,15:0.3,30:0.5"
MAX_COMMAND_ENTRIES = 1000
MAX_SPEED_MPS = 100.0
class DriveError(CpgMjError, ValueError):
    """A bad speed command, speed table or drive setting."""


# ------------------------------------------------------------------------------ command
@dataclasses.dataclass(frozen=True)
class Command:
    """A piecewise-constant speed command: ``speeds[j]`` m/s from ``times[j]`` s on."""

    times: tuple[float, ...]
    speeds: tuple[float, ...]

    def __post_init__(self):
        if not self.times or len(self.times) != len(self.speeds):
            raise DriveError("a command needs at least one TIME:SPEED entry")
        if len(self.times) > MAX_COMMAND_ENTRIES:
            raise DriveError(f"a command has at most {MAX_COMMAND_ENTRIES} entries, got {len(self.times)}")
        for t, v in zip(self.times, self.speeds):
            if not (math.isfinite(t) and math.isfinite(v)):
                raise DriveError(f"command entry {t:g}:{v:g}: times and speeds must be finite")
            if v < 0:
                raise DriveError(f"command entry {t:g}:{v:g}: speed must be >= 0 m/s")
            if v > MAX_SPEED_MPS:
                raise DriveError(f"command entry {t:g}:{v:g}: speed must be <= {MAX_SPEED_MPS:g} m/s")
        if self.times[0] != 0:
            raise DriveError(f"a command must start at time 0, got {self.times[0]:g}")
        for a, b in zip(self.times, self.times[1:]):
            if not b > a:
                raise DriveError(f"command times must increase, got {b:g} after {a:g}")

    def at(self, t) -> np.ndarray:
        """The commanded speed at times ``t`` (s)."""
        idx = np.searchsorted(np.asarray(self.times), np.asarray(t, dtype=float), side="right") - 1
        return np.asarray(self.speeds)[np.maximum(idx, 0)]

    def __str__(self) -> str:
        return ",".join(f"{t:g}:{v:g}" for t, v in zip(self.times, self.speeds))


_ENTRY = re.compile(r"^\s*([^:]+):([^:]+)\s*$")


def parse_command(text: str) -> Command:
    """Parse ``"0:0.1,15:0.3,30:0.5"`` (seconds:m/s, times increasing from 0).

    Raises:
        DriveError: malformed entries, times not increasing from 0, speeds negative or
            not finite.
    """

    if not isinstance(text, str) or not text.strip():
        raise DriveError(f"empty command: expected e.g. {DEFAULT_COMMAND}")
    if len(text) > 100_000:
        raise DriveError("command text is too long")
    times, speeds = [], []
    for part in text.split(","):
        m = _ENTRY.match(part)
        if not m:
            raise DriveError(f"command entry {part.strip()[:40]!r} is not TIME:SPEED")
        try:
            times.append(float(parse_number(m.group(1), "command time")))
            speeds.append(float(parse_number(m.group(2), "command speed")))
        except CpgMjError as e:
            raise DriveError(f"command entry {part.strip()[:40]!r}: {e}") from None
    return Command(tuple(times), tuple(speeds))




# ------------------------------------------------------------------------------ configuration
MAX_SAMPLES = 5_000_000
"""Most recorded samples (runs x control steps) of one drive: all recordings are kept."""

MAX_DWELL_S = 3600.0
MAX_RATE_HZ_S = 100.0
MAX_GAIN = 10.0

DRIVE_BOUNDS = {
    "seconds": SIM_BOUNDS["seconds"],
    "seeds": {"ge": 1, "le": MAX_SEEDS, "integer": True},
    "dwell_s": {"ge": 0, "le": MAX_DWELL_S},
    "max_rate_hz_s": {"gt": 0, "le": MAX_RATE_HZ_S},
    "kp": {"ge": 0, "le": MAX_GAIN},
    "ki": {"ge": 0, "le": MAX_GAIN},
    "thresholds": {"ge": 0, "le": MAX_SPEED_MPS},
    "blend_cycles": {"ge": 0, "le": MAX_BLEND_CYCLES},
}
"""Bounds of DriveConfig's numeric fields (of each entry, for ``thresholds``); ``seconds``
is optional (None: from the command)."""


def _field(default, text: str, **meta):
    return dataclasses.field(default=default, metadata={"help": text, **meta})


@dataclasses.dataclass(frozen=True)
class DriveConfig:
    """A drive: the energy-per-metre selector and its baselines on one course.

    Attributes:
        sim: the physics settings; its ``seconds`` is set from the course.
        course: a course file (TOML, :mod:`cpg_mj.studies.course`) or a shipped course's
            name (``speed-step``, ``climb``); None: the flat course of :attr:`command`.
        command: the speed command, ``"TIME:SPEED,..."`` (s:m/s, times increasing from 0),
            the flat-ground shorthand of a course of duration segments.
        seconds: run length with a command (s); None: the command's last time + 15 s.
        modes: the modes the selector may use (names, flat matrices or TransitionMatrix
            objects; empty: the paper's 8); the threshold baseline needs walk, trot, gallop.
        seeds: seeds 0 .. seeds - 1 per controller.
        data: the robot's drive data (:mod:`cpg_mj.studies.drive_data`; None: the one
            shipped for the robot).
        transitions: a ``transitions.json`` whose safe pairs replace the data's (its style
            ``instant`` for ``blend_cycles`` 0, else its style ``blend``, whose blend must be
            ``blend_cycles``; None: the data's).
        dwell_s: minimum time between the selector's switches for energy (s).
        blend_cycles: every controller's switches blend the transition matrix from the
            old mode's to the new one's over this many gait cycles
            (:attr:`~cpg_mj.sim.config.SimConfig.switch_blend_cycles`); 0: the paper's
            instant switch. The drive data's switches must have been measured with it.
        max_rate_hz_s: fastest gait-frequency change (Hz/s).
        kp, ki: the speed loop's gains, relative (Hz per m/s of error, times f / v; ki per s).
        thresholds: the threshold switcher's speeds ``(v1, v2)`` (m/s): walk < v1 <= trot
            < v2 <= gallop.
        ground_build: how a course's ground is built (:data:`~cpg_mj.studies.terrain.GROUNDS`);
            None: the one the drive data was measured on.
    """

    sim: SimConfig = SimConfig()
    course: str | None = _field(None, "course file (TOML) or shipped course name (speed-step, climb, gentle-climb)",
                                flag="course", default_text="the flat course of --command")
    command: str = _field(DEFAULT_COMMAND, "speed schedule on flat ground, s:m/s", flag="command")
    seconds: float | None = _field(None, "run length with --command, s", flag="seconds",
                                   default_text="the command's last time + 15")
    modes: tuple[TransitionMatrix, ...] = _field((), "comma-separated modes", flag="modes",
                                                   default_text="the paper's 8")
    seeds: int = _field(3, "seeds per controller", flag="seeds")
    data: str | None = _field(None, "drive data file (CoT curves, gaits, safe switches, ground limits)",
                              flag="data", default_text="the robot's shipped one")
    transitions: str | None = _field(None, "transitions.json whose safe pairs replace the data's", flag="transitions",
                                     default_text="the data's")
    dwell_s: float = _field(3.0, "minimum time between switches made for energy, s", flag="dwell")
    blend_cycles: float = _field(1.0, "every switch blends the old mode into the new one over this many gait "
                                 "cycles (0: the paper's instant switch)", flag="blend")
    max_rate_hz_s: float = _field(1.0, "fastest gait-frequency change, Hz/s", flag="max-rate")
    kp: float = _field(0.5, "speed loop proportional gain (relative)", flag="kp")
    ki: float = _field(0.5, "speed loop integral gain (relative, per s)", flag="ki")
    thresholds: tuple[float, float] = _field((0.2, 0.45), "threshold switcher: walk < V1 <= trot < V2 <= gallop",
                                             flag="thresholds")
    ground_build: str | None = _field(None, "how a course's ground is built: boxes end to end with MuJoCo's "
                                      "default contact, or seamless pieces with the contact of the robot's own floor",
                                      flag="ground-build", choices=GROUNDS, default_text="the drive data's")

    def __post_init__(self):
        if not isinstance(self.sim, SimConfig):
            raise ParameterError(f"sim must be a SimConfig, got {type(self.sim).__name__}")
        if self.sim.mapping is None:  # recorded; the drive's gaits are each mode's own (the data's)
            object.__setattr__(self, "sim", dataclasses.replace(self.sim, mapping=self.sim.robot.mapping))
        cmd = parse_command(self.command)
        object.__setattr__(self, "command", str(cmd))
        for name in ("seeds", "dwell_s", "blend_cycles", "max_rate_hz_s", "kp", "ki"):
            object.__setattr__(self, name, number(getattr(self, name), name, **DRIVE_BOUNDS[name]))
        thresholds = self._numbers("thresholds", self.thresholds)
        if len(thresholds) != 2:
            raise DriveError(f"thresholds needs two speeds V1,V2, got {excerpt(self.thresholds)}")
        if not thresholds[0] < thresholds[1]:
            raise ParameterError(f"thresholds must be v1 < v2, got {thresholds[0]:g}, {thresholds[1]:g}")
        object.__setattr__(self, "thresholds", thresholds)
        if self.ground_build is not None and self.ground_build not in GROUNDS:
            raise ParameterError(f"ground_build must be one of {', '.join(GROUNDS)}, got {excerpt(self.ground_build)}")
        for name in ("transitions", "data", "course"):
            v = getattr(self, name)
            if v is not None:
                if not isinstance(v, (str, os.PathLike)) or not os.fspath(v):
                    raise ParameterError(f"{name} must be a file path, got {excerpt(v)}")
                object.__setattr__(self, name, os.fspath(v))
        object.__setattr__(self, "modes", resolve_modes(self.modes if self.modes else None, "drive.modes"))
        if self.seconds is None:
            seconds = max(cmd.times[-1] + 15.0, 10.0)
        else:
            seconds = number(self.seconds, "seconds", **DRIVE_BOUNDS["seconds"])
            object.__setattr__(self, "seconds", seconds)
        if cmd.times[-1] >= seconds:
            raise DriveError(f"the command's last entry ({cmd.times[-1]:g} s) is not before the end of the run "
                             f"({seconds:g} s)")
        if any(v <= 0 for v in cmd.speeds):
            raise DriveError(f"command {cmd}: every commanded speed must be > 0 m/s (a course moves)")

    @staticmethod
    def _numbers(name: str, values) -> tuple[float, ...]:
        if isinstance(values, (str, bytes)) or not isinstance(values, (list, tuple)):
            raise ParameterError(f"{name} must be a list of numbers, got {excerpt(values)}")
        return tuple(float(number(v, name, **DRIVE_BOUNDS[name])) for v in values)

    @property
    def command_seconds(self) -> float:
        """The length of the command's course: :attr:`seconds`, else its last time + 15 s."""
        return self.seconds if self.seconds is not None else max(self.cmd.times[-1] + 15.0, 10.0)

    @property
    def cmd(self) -> Command:
        """The speed command."""
        return parse_command(self.command)

    def replace(self, **settings) -> "DriveConfig":
        """A copy with settings changed by dotted key (see :func:`drive_config`)."""
        return drive_config(settings, self)


def check_size(runs: int, steps: int) -> None:
    """Refuse a drive whose recordings would not fit in memory (before any work)."""
    if runs * steps > MAX_SAMPLES:
        raise DriveError(f"{runs} runs x {steps} control steps is more than {MAX_SAMPLES:.0e} recorded samples "
                         "(about 0.5 kB each): fewer seeds, modes or seconds")


DRIVE_KEYS = {**config.SIM_KEYS, **config.keys_of(DriveConfig, "drive", "drive.", {"sim"}),
              "command": config.Key("command", "drive", "command", False, False)}
"""The settings of a drive: the run's (:data:`cpg_mj.selection.config.SIM_KEYS`, ``seconds``
being ``drive.seconds``), ``drive.<field>``, and ``command`` (= ``drive.command``)."""


def drive_config(settings: Mapping[str, Any], base: DriveConfig | None = None, where: str = "") -> DriveConfig:
    """``base`` (default ``DriveConfig()``) with dotted settings applied.

    Raises:
        ConfigError: a key given twice under its two names; an unknown key;
            ``switch_blend_cycles`` (the drive's is ``drive.blend_cycles``).
    """
    settings = dict(settings)
    if "switch_blend_cycles" in settings:
        raise config.ConfigError(f"{where + ' ' if where else ''}the drive blends its switches itself: use --blend "
                                 "(drive.blend_cycles)")
    for alias, key in (("seconds", "drive.seconds"), ("command", "drive.command")):
        if alias in settings:
            if key in settings:
                raise config.ConfigError(f"{where + ' ' if where else ''}{alias} and {key} are one setting: "
                                         "give it once")
            settings[key] = settings.pop(alias)
    base = DriveConfig() if base is None else base
    return config.apply_study(base, settings, DRIVE_KEYS, "drive", where)
