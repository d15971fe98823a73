"""The experiment configuration: nested frozen dataclasses and one way to change them.

An evaluation is fully described by one :class:`EvalConfig`::

    EvalConfig
      sim: SimConfig          robot, seconds, frequency_hz, control_hz, ramp_s, noise,
                              settle_cycles, friction, added_mass_kg   (cpg_mj.sim.simulation)
        cpg: CPGParams        A, B, eps, k, dt, dead_zone, ...          (cpg_mj.network.params)
        mapping: LegMapping   hip_amplitude, knee_lift, duty_factor     (cpg_mj.robots.legs)
      weights: Weights        stability, energy, speed, gait            (cpg_mj.selection.scoring)
      seeds, settle_s         the evaluation
      modes                   the transition matrices evaluated (default: the paper's 8)

Each dataclass validates its own fields (:mod:`cpg_mj.util.validation`), so a value meets the
same bounds whichever way it enters. Run options (videos, threads, output folder,
progress) are not part of the configuration and not part of any hash.

Settings
--------
Every way of changing a configuration goes through :func:`apply` with a flat mapping of
*dotted keys* to values, the names of :data:`KEYS`:

* the run: ``robot``, ``seconds``, ``frequency_hz``, ``control_hz``, ``ramp_s``,
  ``qpos_noise_rad``, ``phase_noise_rad``, ``state_noise``, ``settle_cycles``,
  ``friction``, ``added_mass_kg``, ``switch_blend_cycles``, ``hip_radius_cap``;
* the evaluation: ``seeds``, ``settle_s``, ``modes`` (a list of mode names or flat
  matrices), ``constraints`` (a constraints file: its modes are evaluated);
* ``cpg.<field>``, ``mapping.<field>``, ``weights.<term>``;
* of the studies (:func:`apply_study`): ``transitions.<field>`` and ``drive.<field>``, the
  fields of :class:`~cpg_mj.studies.transitions_config.TransitionsConfig` and
  :class:`~cpg_mj.studies.drive_config.DriveConfig`, beside the run's keys.

The sources are the command line's ``--set key=value`` (:func:`parse_set`) and
``--config FILE.toml`` (:func:`load_file`: the same keys, as dotted keys or tables), the
shorthand flags (``--seconds``, ``--A``, ...), the Python API's keyword arguments and a
sweep grid's ``[fixed]`` and ``[sweep]`` tables. An unknown key gets a "did you mean".
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cpg_mj.metrics.physics import DEFAULT_SETTLE_S
from cpg_mj.network.constraints import PAPER_CONSTRAINTS, Constraint, enumerate_modes, load_constraints
from cpg_mj.network.modes import TransitionMatrix, name_for, parse_mode
from cpg_mj.network.params import CPGParams
from cpg_mj.robots.legs import LegMapping
from cpg_mj.robots.registry import REGISTRY, ROBOT_FILES, get_robot
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.selection.scoring import Weights
from cpg_mj.sim.config import SimConfig
from cpg_mj.util.errors import CpgMjError, ParameterError
from cpg_mj.util.io import MAX_NESTING, read_toml
from cpg_mj.util.validation import excerpt, number

MAX_SEEDS = 100
"""Most seeds per mode: each is a full simulation of every mode."""


EVAL_BOUNDS = {"seeds": {"ge": 1, "le": MAX_SEEDS, "integer": True}}
"""Bounds of EvalConfig's own numeric fields (``settle_s`` is bounded by the run's seconds)."""


class ConfigError(CpgMjError, ValueError):
    """A setting names an unknown key or has a value of the wrong kind."""


def paper_modes() -> tuple[TransitionMatrix, ...]:
    """The 8 modes the paper's constraints (Table 2) admit, in the paper's order."""
    return tuple(enumerate_modes(4, PAPER_CONSTRAINTS))


def resolve_modes(modes, where: str = "modes") -> tuple[TransitionMatrix, ...]:
    """Modes from names, literal matrices, TransitionMatrix objects or a constraints file.

    Args:
        modes: ``None`` (the paper's 8), a constraints file path (``.toml``), a sequence of
            constraint objects (:mod:`cpg_mj.network.constraints`), or a sequence of mode names,
            flat matrices (``[1, 0, -1, 0, ...]``) and :class:`TransitionMatrix` objects.

    Raises:
        ConfigError / ModeError / ConstraintError: one line; also when the constraints
            admit no mode, or a mode is given twice.
    """
    if modes is None:
        return paper_modes()
    if isinstance(modes, (str, os.PathLike)) and (isinstance(modes, os.PathLike) or modes.endswith(".toml")):
        n, cons = load_constraints(modes)
        found = enumerate_modes(n, cons)
        if not found:
            raise ConfigError(f"constraints file {os.fspath(modes)} admits no mode: nothing to evaluate")
        return tuple(found)
    if isinstance(modes, (str, TransitionMatrix)):
        modes = [modes]
    try:
        items = list(modes)
    except TypeError:
        raise ConfigError(f"{where} must be a list of mode names or matrices, got {excerpt(modes)}") from None
    if items and all(isinstance(c, Constraint) for c in items):
        found = enumerate_modes(4, items)
        if not found:
            raise ConfigError("the constraints admit no mode: nothing to evaluate")
        return tuple(found)
    out = []
    for m in items:
        if isinstance(m, TransitionMatrix):
            out.append(m)
        elif isinstance(m, str):
            out.append(parse_mode(m))
        elif isinstance(m, (list, tuple)):
            c = TransitionMatrix.from_flat(m).c
            out.append(TransitionMatrix(c, name_for(c)))
        else:
            raise ConfigError(f"{where}: {excerpt(m)} is not a mode name or matrix")
    if not out:
        raise ConfigError(f"{where} is empty: give at least one mode")
    names = [m.name for m in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise ConfigError(f"{where} names mode {dup!r} twice")
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Everything that defines an evaluation (see the module docstring).

    Attributes:
        sim: physics run settings (robot, seconds, frequency, mapping, CPG parameters).
        seeds: number of seeds per mode (seeds 0 .. seeds - 1), 1 to :data:`MAX_SEEDS`.
        weights: score weights.
        settle_s: metrics ignore the first ``settle_s`` seconds (ramp-in and settling).
        modes: the transition matrices evaluated; empty means the paper's 8 (Tables 1
            and 3, the modes Table 2's constraints admit). Every mode gets the same
            robot, leg mapping and CPG parameters.
        scenarios: the scenarios of :mod:`cpg_mj.studies.scenarios` evaluated besides flat
            ground (``("all",)`` for every one; ``cpg-mj evaluate --scenario``).
        scenario_weights: ``((scenario, weight), ...)`` of the overall selection over
            scenarios (a scenario left out weighs 1); also the ``[scenarios]`` table of
            a weights file.
    """

    sim: SimConfig = SimConfig()
    seeds: int = dataclasses.field(default=3, metadata={"help": "seeds per mode", "flag": "seeds"})
    weights: Weights = Weights()
    settle_s: float = DEFAULT_SETTLE_S
    modes: tuple[TransitionMatrix, ...] = ()
    scenarios: tuple[str, ...] = ()
    scenario_weights: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not isinstance(self.sim, SimConfig):
            raise ParameterError(f"sim must be a SimConfig, got {type(self.sim).__name__}")
        if not isinstance(self.weights, Weights):
            raise ParameterError(f"weights must be a Weights, got {type(self.weights).__name__}")
        if self.sim.mapping is None:  # record the mapping actually used
            object.__setattr__(self, "sim", dataclasses.replace(self.sim, mapping=self.sim.robot.mapping))
        for name, bounds in EVAL_BOUNDS.items():
            object.__setattr__(self, name, number(getattr(self, name), name, **bounds))
        object.__setattr__(self, "settle_s", number(self.settle_s, "settle_s", ge=0, le=self.sim.seconds))
        if self.sim.seconds - self.settle_s < 1.0:
            raise ParameterError(
                f"seconds ({self.sim.seconds:g}) must exceed the settle time ({self.settle_s:g} s) by at least 1 s"
            )
        modes = resolve_modes(self.modes if self.modes else None)
        for m in modes:
            if m.n != self.sim.cpg.n:
                raise ParameterError(f"mode {m.name} has {m.n} CPGs; the quadruped needs {self.sim.cpg.n}")
        object.__setattr__(self, "modes", modes)
        sc = self.scenarios
        object.__setattr__(self, "scenarios", parse_scenarios(list(sc) if isinstance(sc, (list, tuple)) else sc))
        sw = []
        for item in self.scenario_weights:
            if not (isinstance(item, (list, tuple)) and len(item) == 2):
                raise ParameterError(f"scenario_weights entries must be [scenario, weight] pairs, got {excerpt(item)}")
            name = parse_scenarios([item[0]])
            if len(name) != 1:
                raise ParameterError(f"scenario_weights: {item[0]!r} names more than one scenario")
            if any(k == name[0] for k, _ in sw):
                raise ParameterError(f"scenario_weights: {name[0]!r} is given more than once")
            sw.append((name[0], number(item[1], f"scenario_weights.{name[0]}", ge=0, le=1e6)))
        object.__setattr__(self, "scenario_weights", tuple(sw))

    @property
    def seed_list(self) -> list[int]:
        """The seeds, ``0 .. seeds - 1``."""
        return list(range(self.seeds))

    def replace(self, **settings) -> "EvalConfig":
        """A copy with settings changed by dotted key (see :func:`apply`)."""
        return apply(self, settings)


SCENARIOS = ("flat", "push", "friction", "slope", "rough", "payload")
"""The scenario suite's scenarios (:mod:`cpg_mj.studies.scenarios`), in report order."""


def parse_scenarios(names) -> tuple[str, ...]:
    """Scenario names from a list (``"all"`` for every one), in :data:`SCENARIOS` order.

    Raises:
        ParameterError: an unknown name.
    """
    if isinstance(names, str):
        names = [names]
    out = set()
    for n in names or ():
        n = str(n).strip()
        if n == "all":
            out.update(SCENARIOS)
        elif n in SCENARIOS:
            out.add(n)
        else:
            raise ParameterError(f"unknown scenario {n!r}; the scenarios are {', '.join(SCENARIOS)} or all")
    return tuple(s for s in SCENARIOS if s in out)


# ------------------------------------------------------------------------------ keys
@dataclasses.dataclass(frozen=True)
class Key:
    """A setting: ``owner`` is sim, eval, cpg, mapping or weights; ``field`` its field."""

    key: str
    owner: str
    field: str
    numeric: bool
    sequence: bool


def keys_of(cls, owner: str, prefix: str = "", skip=()) -> dict[str, Key]:
    """The settings of a configuration dataclass's fields: ``prefix + field`` -> :class:`Key`
    (a field whose default is a number, or None with a float type, takes numbers only)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        d = f.default if f.default is not dataclasses.MISSING else None
        typ = str(f.type)
        numeric = (isinstance(d, (int, float)) and not isinstance(d, bool)) or (d is None and "float" in typ
                                                                               and "tuple" not in typ)
        out[prefix + f.name] = Key(prefix + f.name, owner, f.name, numeric, isinstance(d, tuple))
    return out


def _keys() -> dict[str, Key]:
    out = {}
    for owner, cls, prefix, skip in (("sim", SimConfig, "", {"mapping", "cpg"}),
                                     ("eval", EvalConfig, "", {"sim", "weights", "modes"}),
                                     ("cpg", CPGParams, "cpg.", set()),
                                     ("mapping", LegMapping, "mapping.", set()),
                                     ("weights", Weights, "weights.", set())):
        out.update(keys_of(cls, owner, prefix, skip))
    out["modes"] = Key("modes", "eval", "modes", False, True)
    out["constraints"] = Key("constraints", "eval", "constraints", False, False)
    return out


KEYS: dict[str, Key] = _keys()
"""Every setting by its dotted key (found from the dataclasses: a new field is a key)."""

SIM_KEYS: dict[str, Key] = {k: p for k, p in KEYS.items() if p.owner in ("sim", "cpg", "mapping")}
"""The settings of one simulation (:func:`apply_sim`): the run, ``cpg.*`` and ``mapping.*``."""


def unknown_key(key: str, where: str = "", keys: Mapping[str, Key] = KEYS) -> ConfigError:
    """The error for an unknown key, with a "did you mean" and the list of known keys."""
    near = [k for k in keys if k.endswith("." + key)] or difflib.get_close_matches(key, list(keys), n=1, cutoff=0.6)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    groups: dict[str, list[str]] = {}
    for k in keys:
        head, _, tail = k.rpartition(".")
        groups.setdefault(head, []).append(tail)
    known = "; ".join(", ".join(v) if not h else f"{h}.{{{', '.join(v)}}}" for h, v in groups.items())
    pre = f"{where} " if where else ""
    return ConfigError(f"{pre}unknown parameter {excerpt(key)}{hint}; known: {known}")


def _scalar_ok(v, depth: int = 0) -> bool:
    if isinstance(v, (bool, int, float, str)):
        return True
    return isinstance(v, (list, tuple)) and depth < 3 and all(_scalar_ok(x, depth + 1) for x in v)


def check_value(key: str, v, where: str = "", keys: Mapping[str, Key] = KEYS) -> None:
    """Kind checks the dataclasses cannot make (a string where a number belongs).

    Raises:
        ConfigError: unknown key, or a value of the wrong kind.
    """
    pre = f"{where} " if where else ""
    if key not in keys:
        raise unknown_key(key, where, keys)
    if isinstance(v, (CPGParams, LegMapping, Weights)):
        return
    if key == "robot" and isinstance(v, (RobotSpec, os.PathLike)):
        return
    p = keys[key]
    if not _scalar_ok(v):
        raise ConfigError(f"{pre}{key} has an unsupported value {excerpt(v)} (use numbers, strings or lists)")
    if p.numeric and isinstance(v, str):
        raise ConfigError(f"{pre}{key} must be a number, got {excerpt(v)}")
    if isinstance(v, (list, tuple)) and not p.sequence:
        raise ConfigError(f"{pre}{key} must be a single value, got the list {excerpt(v)}")


def flatten(table: Mapping, where: str = "", prefix: str = "", out: dict | None = None) -> dict:
    """``{"cpg": {"A": 0.6}}`` -> ``{"cpg.A": 0.6}``; a key given twice is an error."""
    out = {} if out is None else out
    for k, v in table.items():
        key = prefix + str(k)
        if isinstance(v, Mapping):
            flatten(v, where, key + ".", out)
        elif key in out:
            raise ConfigError(f"{where + ': ' if where else ''}parameter {excerpt(key)} is given twice")
        else:
            out[key] = v
    return out


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _groups(settings: Mapping[str, Any], where: str) -> tuple[dict, dict]:
    groups: dict[str, dict] = {"sim": {}, "eval": {}, "cpg": {}, "mapping": {}, "weights": {}}
    whole: dict[str, Any] = {}
    for key, v in settings.items():
        if key in ("cpg", "mapping", "weights") and isinstance(v, (CPGParams, LegMapping, Weights)):
            whole[key] = v
            continue
        check_value(key, v, where)
        p = KEYS[key]
        groups[p.owner][p.field] = _tuples(v)
    return groups, whole


def _apply_sim(sim: SimConfig, groups: dict, whole: dict) -> SimConfig:
    changes = dict(groups["sim"])
    robot_changed = "robot" in changes
    if robot_changed:  # resolved once, here (an unknown robot is refused by name)
        changes["robot"] = get_robot(changes["robot"])
    cpg = whole.get("cpg") or (dataclasses.replace(sim.cpg, **groups["cpg"]) if groups["cpg"] else sim.cpg)
    if "mapping" in whole:
        mapping = whole["mapping"]
    else:
        start = changes["robot"].mapping if robot_changed else sim.mapping
        if start is None:
            start = sim.robot.mapping
        mapping = dataclasses.replace(start, **groups["mapping"]) if groups["mapping"] else start
    return dataclasses.replace(sim, cpg=cpg, mapping=mapping, **changes)


def _base_sim(groups: dict) -> SimConfig:
    """The default SimConfig, on the robot the settings name if they name one (resolved
    here, once; ``groups`` then holds the spec), so the default robot is not derived for
    nothing."""
    if "robot" not in groups["sim"]:
        return SimConfig()
    groups["sim"]["robot"] = get_robot(groups["sim"]["robot"])
    return SimConfig(robot=groups["sim"]["robot"])


def apply_sim(base: SimConfig | None, settings: Mapping[str, Any], where: str = "") -> SimConfig:
    """A new :class:`SimConfig`: ``base`` with the run, ``cpg.*`` and ``mapping.*`` settings.

    Raises:
        ConfigError: a key of the evaluation (``seeds``, ``weights.*``, ...): a single
            simulation has no such setting.
    """
    groups, whole = _groups(settings, where)
    extra = sorted(groups["eval"]) + [f"weights.{k}" for k in groups["weights"]] + (
        ["weights"] if "weights" in whole else [])
    if extra:
        raise ConfigError(f"{where + ' ' if where else ''}{extra[0]} is a setting of an evaluation, "
                          "not of a single simulation")
    return _apply_sim(_base_sim(groups) if base is None else base, groups, whole)


def apply(base: EvalConfig | None, settings: Mapping[str, Any], where: str = "") -> EvalConfig:
    """A new :class:`EvalConfig`: ``base`` (default ``EvalConfig()``) with ``settings`` applied.

    Args:
        base: the configuration to start from.
        settings: dotted keys (:data:`KEYS`) to values. ``cpg``, ``mapping`` and
            ``weights`` may also be given whole, as dataclass objects. Changing ``robot``
            without a ``mapping.*`` key uses the new robot's default mapping.
        where: prefix of error messages (``"grid file g.toml: point 2 of 9"``).

    Raises:
        ConfigError, ParameterError: one line naming the key.
    """
    groups, whole = _groups(settings, where)
    base = EvalConfig(sim=_base_sim(groups)) if base is None else base
    sim = _apply_sim(base.sim, groups, whole)
    weights = whole.get("weights") or (
        dataclasses.replace(base.weights, **groups["weights"]) if groups["weights"] else base.weights)
    ev = dict(groups["eval"])
    modes = base.modes
    pre = where + " " if where else ""
    if "constraints" in ev and "modes" in ev:
        raise ConfigError(f"{pre}give modes or constraints, not both")
    if "constraints" in ev:
        c = ev.pop("constraints")
        if not isinstance(c, str) or not c:
            raise ConfigError(f"{pre}constraints must be a file path, got {excerpt(c)}")
        modes = resolve_modes(Path(c), "constraints")
    if "modes" in ev:
        modes = resolve_modes(ev.pop("modes"))
    return dataclasses.replace(base, sim=sim, weights=weights, modes=modes, **ev)


def apply_study(base, settings: Mapping[str, Any], keys: Mapping[str, Key], owner: str, where: str = ""):
    """A new study configuration: ``base`` (a frozen dataclass with a ``sim`` field) with
    ``settings`` applied: keys of ``owner`` (``transitions.seeds``, ...) set its own
    fields, the others go to its :class:`SimConfig` (:func:`apply_sim`).

    Raises:
        ConfigError, ParameterError: one line naming the key.
    """
    own, rest = {}, {}
    for key, v in settings.items():
        check_value(key, v, where, keys)
        if keys[key].owner == owner:
            own[keys[key].field] = _tuples(v)
        else:
            rest[key] = v
    sim = apply_sim(base.sim, rest, where) if rest else base.sim
    return dataclasses.replace(base, sim=sim, **own)


# ------------------------------------------------------------------------------ sources
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_INT = re.compile(r"^[+-]?\d+$")


def parse_number(text: str, name: str) -> float | int:
    """A number written on the command line: digits, a point, an exponent, ``inf``, ``nan``.

    Python's ``float("1_0")`` is 10; here it is an error, as are hex and other spellings.

    Raises:
        ParameterError: ``<name> must be a number, got '<text>'``.
    """
    t = str(text).strip()
    if _INT.match(t):
        return int(t)
    if _NUMBER.match(t):
        return float(t)
    if t.lower().lstrip("+-") in ("inf", "infinity", "nan"):
        return float(t)
    raise ParameterError(f"{name} must be a number, got {excerpt(text)}")


def parse_value(text: str, key: str):
    """The value of ``--set key=TEXT``: a number, ``true``/``false``, a TOML-style list
    (``[0.1, 0.2]``, ``["walk", "trot"]``) or else the text itself (``upper``, ``go1``)."""
    t = text.strip()
    if t in ("true", "false"):
        return t == "true"
    try:
        return parse_number(t, key)
    except ParameterError:
        pass
    if t.startswith("["):
        if t.count("[") > MAX_NESTING:
            raise ConfigError(f"--set {key}: value nests deeper than {MAX_NESTING} levels")
        try:
            return tomllib.loads(f"v = {t}")["v"]
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"--set {key}: not a valid list {excerpt(t)} ({' '.join(str(e).split())})") from None
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "\"'":
        return t[1:-1]
    return t


def parse_set(items, keys: Mapping[str, Key] = KEYS) -> dict[str, Any]:
    """``["cpg.A=0.6", "mapping.knee_lift=0.5"]`` -> ``{"cpg.A": 0.6, ...}`` (keys checked
    against ``keys``: :data:`KEYS`, or a study's keys)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set needs KEY=VALUE, got {excerpt(item)}")
        if key not in keys:
            raise unknown_key(key, "--set", keys)
        if key in out:
            raise ConfigError(f"--set {key} is given twice")
        out[key] = parse_value(text, key)
    return out


def load_file(path: str | os.PathLike, keys: Mapping[str, Key] = KEYS) -> dict[str, Any]:
    """Settings from a configuration file (TOML; the keys of ``keys`` (:data:`KEYS`, or a
    study's), dotted or as tables). A ``constraints`` path is relative to the file's folder.

    Raises:
        ConfigError: unreadable file, invalid TOML, an unknown key or a wrong kind.
    """
    p = Path(path)
    where = f"config file {p}:"
    data = read_toml(p, f"config file {p}", ConfigError)
    settings = flatten(data, where.rstrip(":"))
    for k, v in settings.items():
        check_value(k, v, where, keys)
    c = settings.get("constraints")
    if isinstance(c, str) and c and not Path(c).is_absolute():
        settings["constraints"] = str(p.parent / c)
    return settings


def robot_setting(robot: RobotSpec):
    """A configuration's robot as a setting: its registry name if it is that registered
    robot, else its description file, else (a spec made in Python) the spec itself."""
    if robot.description is not None:
        reg = REGISTRY.get(robot.name)
        if reg is not None and Path(robot.description).resolve() == (ROBOT_FILES / reg).resolve():
            return robot.name
        return str(robot.description)
    return robot


def to_settings(cfg: EvalConfig) -> dict[str, Any]:
    """The flat settings of a configuration (every key of :data:`KEYS` but constraints and
    unset optional ones; ``modes`` as flat matrices): ``apply(None, to_settings(cfg))``
    rebuilds it."""
    sim, out = cfg.sim, {}
    for k, p in KEYS.items():
        if k == "constraints":
            continue
        if k == "modes":
            out[k] = [list(m.flat) for m in cfg.modes]
            continue
        obj = {"sim": sim, "eval": cfg, "cpg": sim.cpg, "mapping": sim.mapping, "weights": cfg.weights}[p.owner]
        v = getattr(obj, p.field)
        if k == "robot":
            v = robot_setting(sim.robot)
        out[k] = [list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v, tuple) else v
    return {k: v for k, v in out.items() if v is not None}
