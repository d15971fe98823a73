"""Command-line option types and the flags shared by several commands."""


from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from cpg_mj.network.params import DEAD_ZONES, CPGParams
from cpg_mj.selection import config
from cpg_mj.selection.config import parse_number
from cpg_mj.util.errors import CpgMjError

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


def at_most(parse, name, hi):
    """Wrap an argparse type so that values above ``hi`` are refused before any work."""

    def check(text):
        v = parse(text)
        if v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text}")
        return v

    return check


# ----------------------------------------------------------------------------- shared flags
CPG_FLAGS = (("A", "A", "amplitude parameter, output 2A (0.5)"), ("B", "B", "natural frequency (1)"),
              ("eps", "eps", "nonlinearity coefficient (0.2)"), ("k", "k", "phase-control gain (1)"),
              ("dt", "dt", "RK4 step, network time (0.1)"),
              ("dead_zone_width", "dead-zone-width", "dead-zone threshold (0.3)"),
              ("tau", "tau", "fix tau instead of measuring it (eq. 6)"))
MAPPING_FLAGS = (("hip_amplitude", "hip swing amplitude, rad"), ("knee_lift", "knee lift at mid-swing, rad"),
                  ("duty_factor", "fraction of the cycle a foot is down"))


def add_cpg_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("CPG parameters (paper defaults; shorthands for --set cpg.NAME=VALUE)")
    for field, flag, text in CPG_FLAGS:
        g.add_argument(f"--{flag}", dest=f"cpg_{field}", default=None, metavar="X", help=text)
    g.add_argument("--dead-zone", dest="cpg_dead_zone", choices=DEAD_ZONES, default=None,
                   help="b_i dead-zone reading (upper)")


def add_mapping_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("leg mapping (default: the robot's own; shorthands for --set mapping.NAME=VALUE)")
    for field, text in MAPPING_FLAGS:
        g.add_argument(f"--{field.replace('_', '-')}", dest=f"mapping_{field}", default=None, metavar="X",
                       help=text)


def add_config_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("configuration (see README: the configuration)")
    g.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="configuration file (TOML): any setting by its dotted key")
    g.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                   help="one setting, e.g. --set cpg.A=0.6 --set mapping.knee_lift=0.5 (repeatable)")


def flag_settings(args) -> dict:
    """The settings the shorthand flags give (only flags the user set)."""
    out = {}
    for name, value in vars(args).items():
        if value is None:
            continue
        if name.startswith("cpg_"):
            field = name[4:]
            out[f"cpg.{field}"] = value if field == "dead_zone" else parse_number(value, field)
        elif name.startswith("mapping_"):
            field = name[8:]
            try:
                out[f"mapping.{field}"] = parse_number(value, field)
            except CpgMjError:
                raise CpgMjError(f"leg mapping flags must be numbers, got {{{field!r}: {value!r}}}") from None
    for attr, key in (("robot", "robot"), ("seconds", "seconds"), ("frequency", "frequency_hz"),
                      ("seeds", "seeds"), ("constraints", "constraints")):
        v = getattr(args, attr, None)
        if v is not None:
            out[key] = str(v) if isinstance(v, Path) else v
    return out


def settings_from_args(args) -> dict:
    """Settings of a command: its ``--config`` file, then ``--set``, then shorthand flags.

    A key given both by ``--set`` and by a shorthand flag is an error (which one was meant?).
    """
    settings = config.load_file(args.config) if getattr(args, "config", None) else {}
    sets = config.parse_set(getattr(args, "settings", []))
    flags = flag_settings(args)
    both = sorted(set(sets) & set(flags))
    if both:
        raise config.ConfigError(f"{both[0]} is given both by --set and by its own flag")
    settings.update(sets)
    settings.update(flags)
    return settings


def cpg_params_from_args(args) -> CPGParams:
    changes = {k[4:]: v for k, v in flag_settings(args).items() if k.startswith("cpg.")}
    return dataclasses.replace(CPGParams(), **changes)


# --------------------------------------------------------------------------- commands
