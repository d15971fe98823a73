"""Command-line option types and the flags shared by several commands."""


from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

from cpg_mj.network.params import CPG_BOUNDS, CPGParams
from cpg_mj.robots.legs import MAPPING_BOUNDS, LegMapping
from cpg_mj.selection import config
from cpg_mj.selection.config import EVAL_BOUNDS, EvalConfig, parse_number
from cpg_mj.sim.config import SIM_BOUNDS, SimConfig
from cpg_mj.studies.drive_config import DRIVE_BOUNDS, DriveConfig
from cpg_mj.studies.transitions_config import TRANSITIONS_BOUNDS, TransitionsConfig
from cpg_mj.studies.tune_config import TUNE_BOUNDS, TuneConfig
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.validation import number

EXIT_USAGE = 2

MAX_SEED = 2**63 - 1
"""Seeds are stored as int64 in recordings; a larger one would become a pickled object."""
MAX_SIGNAL_STEPS = 10**6
MAX_BENCH_STEPS = 20000
MAX_BENCH_SIZE = 1024
MAX_JOBS = 256
MAX_BENCH_ROUNDS = 50


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):  # noqa: D401 - argparse API
        where = self.prog.partition(" ")[2]
        raise CpgMjError(f"{where}: {message}" if where else message)


# ----------------------------------------------------------------------------- flag types
def int_at_least(name: str, lo: int):
    """An argparse type: an integer >= ``lo``, else a one-line error naming the flag."""

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if "_" in str(text):
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}")
        if v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be >= {lo}, got {v}")
        return v

    return parse


def out_path(text: str) -> Path:
    """An argparse type for ``--out``: not empty (``""`` would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--out must not be empty (it would write into the current folder)")
    return Path(text)


def positive_int(name):
    return int_at_least(name, 1)


def nonneg_int(name):
    return int_at_least(name, 0)


def finite_float(name, positive=True):
    def parse(text):
        try:
            v = float(parse_number(text, name))
        except CpgMjError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        if v != v or v in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if positive and v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text}")
        return v

    return parse


def finite_list(name):
    """A comma-separated list of positive finite numbers."""
    one = finite_float(name)

    def parse(text):
        items = [x.strip() for x in str(text).split(",")]
        if not items or any(not x for x in items):
            raise argparse.ArgumentTypeError(f"{name} must be numbers separated by commas, got {text!r}")
        return tuple(one(x) for x in items)
    return parse


def at_most(parse, name, hi):
    """Wrap an argparse type so that values above ``hi`` are refused before any work."""

    def check(text):
        v = parse(text)
        if v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text}")
        return v

    return check


# ----------------------------------------------------------------------------- generated flags
FIELD_BOUNDS = {SimConfig: SIM_BOUNDS, EvalConfig: EVAL_BOUNDS, CPGParams: CPG_BOUNDS, LegMapping: MAPPING_BOUNDS,
                TransitionsConfig: TRANSITIONS_BOUNDS, DriveConfig: DRIVE_BOUNDS, TuneConfig: TUNE_BOUNDS}
"""The bounds table of each configuration dataclass: the one its ``__post_init__`` uses."""

_INT = re.compile(r"^\s*[+-]?\d+\s*$")


def field_of(cls, name: str) -> dataclasses.Field:
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def default_text(f: dataclasses.Field) -> str:
    """How a field's default reads in ``--help``."""
    if "default_text" in f.metadata:
        return f.metadata["default_text"]
    d = f.default
    if isinstance(d, tuple):
        return ",".join(format(x, "g") if isinstance(x, float) else str(x) for x in d) if d else "none"
    return format(d, "g") if isinstance(d, float) else str(d)


def field_parser(cls, f: dataclasses.Field, label: str, whole: bool = False, kind_error: str | None = None):
    """The argparse type of a field's flag: the field's kind and its bounds
    (:data:`FIELD_BOUNDS`), refused in one line naming ``label`` and the bound.

    ``whole``: check by making ``cls`` with the value (its own message, e.g. an interval).
    """
    bounds = FIELD_BOUNDS[cls].get(f.name, {})
    d = f.default
    if isinstance(d, bool) or isinstance(d, str) or (d is None and "float" not in str(f.type)):
        return None
    first = d[0] if isinstance(d, tuple) and d else d
    if isinstance(d, tuple) and not isinstance(first, (int, float)):
        return lambda text: tuple(x.strip() for x in text.split(","))
    integer = bounds.get("integer", False) or (isinstance(first, int) and not isinstance(first, bool))

    def one(text):
        try:
            if integer:
                if not _INT.match(text):
                    raise CpgMjError(f"{label} must be an integer, got {text!r}")
                v = int(text)
            else:
                v = parse_number(text, label)
        except CpgMjError as e:
            raise argparse.ArgumentTypeError(kind_error.format(field=f.name, text=text) if kind_error
                                             else str(e)) from None
        try:
            if whole:
                dataclasses.replace(cls(), **{f.name: v})
                return v
            return number(v, label, **bounds)
        except CpgMjError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    if isinstance(d, tuple):
        return lambda text: tuple(one(x) for x in text.split(","))
    return one


def add_field_flags(g, cls, prefix: str = "", fields=None, label: str = "flag", whole: bool = False,
                    helps: dict | None = None, kind_error: str | None = None, default_note: str | None = None):
    """Add a flag per field of ``cls``: name (``metadata["flag"]``, else the field's name
    with dashes), help and default from the field, bounds from :data:`FIELD_BOUNDS`.

    The flag's dest is the setting's dotted key (``prefix + field``); its argparse default
    is None (not given), the field's default is in the help and on the action
    (``action.field_default``).

    Args:
        fields: the fields to add (default: every field with a ``flag`` in its metadata).
        label: ``"flag"``: errors name the flag (``--phases``); ``"key"``: the dotted key.
        helps: help text overrides by field name.
        default_note: the default said in the help instead of the field's (``"the robot's own"``).
    """
    names = fields if fields is not None else [f.name for f in dataclasses.fields(cls) if "flag" in f.metadata]
    out = []
    for name in names:
        f = field_of(cls, name)
        flag = "--" + f.metadata.get("flag", name.replace("_", "-"))
        key = prefix + name
        text = (helps or {}).get(name, f.metadata["help"])
        note = default_note if default_note is not None else default_text(f)
        kw = {"choices": f.metadata["choices"]} if "choices" in f.metadata else {}
        typ = field_parser(cls, f, flag if label == "flag" else key, whole, kind_error)
        if typ is not None:
            kw["type"] = typ
        a = g.add_argument(flag, dest=key, default=None, metavar="X" if not kw.get("choices") else None,
                           help=f"{text} (default: {note})", **kw)
        a.field_class, a.field_name, a.field_default, a.field_key = cls, name, f.default, key
        out.append(a)
    return out


# ----------------------------------------------------------------------------- shared flags
def add_cpg_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("CPG parameters (paper defaults; shorthands for --set cpg.NAME=VALUE)")
    add_field_flags(g, CPGParams, "cpg.", ["A", "B", "eps", "k", "dt", "dead_zone_width", "tau", "dead_zone"],
                    label="key", whole=True)


def add_mapping_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("leg mapping (default: the robot's own; shorthands for --set mapping.NAME=VALUE)")
    add_field_flags(g, LegMapping, "mapping.", ["hip_amplitude", "knee_lift", "duty_factor"], label="key",
                    whole=True, kind_error="leg mapping flags must be numbers, got {{{field!r}: {text!r}}}",
                    default_note="the robot's own")


def add_config_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("configuration (see README: the configuration)")
    g.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="configuration file (TOML): any setting by its dotted key")
    g.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                   help="one setting, e.g. --set cpg.A=0.6 --set mapping.knee_lift=0.5 (repeatable)")


def flag_settings(args, keys=None) -> dict:
    """The settings the shorthand flags give (only flags the user set): every flag whose
    dest is a dotted key of ``keys`` (default: the command's, else :data:`config.KEYS`)."""
    keys = keys if keys is not None else getattr(args, "config_keys", config.KEYS)
    out = {}
    for name, value in vars(args).items():
        if name == "command":  # the subcommand's name, not drive's top-level ``command`` setting
            continue
        if value is not None and name in keys:
            out[name] = str(value) if isinstance(value, Path) else value
    return out


def settings_from_args(args) -> dict:
    """Settings of a command: its ``--config`` file, then ``--set``, then shorthand flags
    (the keys of the command's configuration: ``args.config_keys``, else :data:`config.KEYS`).

    A key given both by ``--set`` and by a shorthand flag is an error (which one was meant?).
    """
    keys = getattr(args, "config_keys", config.KEYS)
    settings = config.load_file(args.config, keys) if getattr(args, "config", None) else {}
    sets = config.parse_set(getattr(args, "settings", []), keys)
    flags = flag_settings(args, keys)
    both = sorted(set(sets) & set(flags))
    if both:
        raise config.ConfigError(f"{both[0]} is given both by --set and by its own flag")
    settings.update(sets)
    settings.update(flags)
    return settings


def cpg_params_from_args(args) -> CPGParams:
    changes = {k[4:]: v for k, v in flag_settings(args, config.KEYS).items() if k.startswith("cpg.")}
    return dataclasses.replace(CPGParams(), **changes)


# --------------------------------------------------------------------------- commands
