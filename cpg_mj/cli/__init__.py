"""Command line: ``cpg-mj <command>`` (also ``python -m cpg_mj``).

A thin layer over the library: each command turns its flags into settings of its
configuration dataclass (:mod:`cpg_mj.selection.config` for simulate, evaluate and sweep;
:class:`~cpg_mj.studies.transitions_config.TransitionsConfig` and
:class:`~cpg_mj.studies.drive_config.DriveConfig` for transitions and drive: ``--config
FILE.toml`` and ``--set KEY=VALUE`` on all five), calls the same functions a Python user
calls (evaluate builds its configuration with :func:`cpg_mj.api.make_config`), and prints.
The shorthand flags are generated from the dataclass fields (name, default, help and
bounds: :func:`cpg_mj.cli.options.add_field_flags`). Every user error prints one line,
``cpg-mj: error: ...``, and exits with status 2; no result file is left half-written
(see :mod:`cpg_mj.util.io`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cpg_mj.cli.commands import (
    cmd_bench,
    cmd_drive,
    cmd_evaluate,
    cmd_modes,
    cmd_paper,
    cmd_robots,
    cmd_signals,
    cmd_simulate,
    cmd_sweep,
    cmd_transitions,
    cmd_tune,
)
from cpg_mj.cli.options import (
    EXIT_USAGE,
    MAX_BENCH_ROUNDS,
    MAX_BENCH_STEPS,
    MAX_JOBS,
    MAX_SEED,
    MAX_SIGNAL_STEPS,
    Parser,
    add_config_flags,
    add_cpg_flags,
    add_field_flags,
    add_mapping_flags,
    at_most,
    finite_float,
    finite_list,
    int_at_least,
    nonneg_int,
    out_path,
    positive_int,
)
from cpg_mj.selection.config import EvalConfig
from cpg_mj.sim.config import MAX_SECONDS, SimConfig
from cpg_mj.studies.drive_config import DRIVE_KEYS, DriveConfig
from cpg_mj.studies.transitions_config import TRANSITIONS_KEYS, TransitionsConfig
from cpg_mj.studies.tune_config import TUNE_KEYS, TuneConfig
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.version import VERSION as __version__


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="cpg-mj", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"cpg-mj {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")
    sub.required = True
    for add in (_modes, _signals, _simulate, _evaluate, _bench, _sweep, _robots, _transitions, _drive, _tune, _paper):
        add(sub)
    return p


def _run_flags(p, seeds: bool = False) -> None:
    """``--seconds`` and ``--frequency`` (SimConfig's fields), ``--seeds`` (EvalConfig's)."""
    g = p.add_argument_group("the run (shorthands for --set seconds=..., frequency_hz=..."
                             + (", seeds=...)" if seeds else ")"))
    add_field_flags(g, SimConfig, "", ["seconds", "frequency_hz"])
    if seeds:
        add_field_flags(g, EvalConfig, "", ["seeds"])


def _sim_flags(p) -> None:
    add_config_flags(p)
    add_mapping_flags(p)
    add_cpg_flags(p)


def _modes(sub) -> None:
    m = sub.add_parser("modes", help="list the modes that satisfy the designer constraints")
    m.add_argument("--json", action="store_true", help="print JSON")
    m.add_argument("--constraints", type=Path, help="constraints file (TOML); default: the paper's")
    m.set_defaults(func=cmd_modes)


def _signals(sub) -> None:
    s = sub.add_parser("signals", help="integrate the bare network through a schedule")
    s.add_argument("--schedule", required=True, help='e.g. "0:bound,1500:mode4,2000:trot"')
    s.add_argument("--steps", type=at_most(positive_int("--steps"), "--steps", MAX_SIGNAL_STEPS), required=True)
    s.add_argument("--out", type=out_path, required=True, help="output .npz")
    add_cpg_flags(s)
    s.set_defaults(func=cmd_signals)


def _simulate(sub) -> None:
    sim = sub.add_parser("simulate", help="drive a MuJoCo quadruped with the network; record a run")
    sim.add_argument("--robot", default=None, help=ROBOT_HELP)
    which = sim.add_mutually_exclusive_group(required=True)
    which.add_argument("--mode", help="mode name (cpg-mj modes) or literal matrix")
    which.add_argument("--schedule", help='switches in control steps, e.g. "0:bound,1500:mode4,2000:trot"')
    _run_flags(sim)
    sim.add_argument("--seed", type=at_most(nonneg_int("--seed"), "--seed", MAX_SEED), default=0)
    sim.add_argument("--single", action="store_true", help="use a plain MjData instead of mujoco.batch")
    sim.add_argument("--out", type=out_path, required=True, help="output .npz")
    _sim_flags(sim)
    sim.set_defaults(func=cmd_simulate)


def _evaluate(sub) -> None:
    ev = sub.add_parser("evaluate", help="main job: run, score and rank the modes; write a run folder")
    ev.add_argument("--robot", default=None, help=ROBOT_HELP)
    _run_flags(ev, seeds=True)
    ev.add_argument("--constraints", type=Path, default=None,
                    help="designer constraints file (TOML): evaluate the modes it admits (default: the paper's 8)")
    ev.add_argument("--weights", type=Path, default=None, help="TOML file of score weights")
    ev.add_argument("--no-video", action="store_true", help="skip videos and the contact sheet")
    ev.add_argument("--scenario", action="append", metavar="NAME",
                    help="also run a scenario: flat, push, friction, slope, rough, payload, or all "
                         "(all also sweeps the CoT-speed range); repeatable")
    mg = ev.add_argument_group("matched speeds: each mode with its own gait, compared at the same speed")
    mg.add_argument("--gaits", type=Path, default=None, metavar="FILE",
                    help="gaits file (cpg-mj tune's gaits.toml, or written by hand): compare the modes at "
                         "matched speeds, each with its own gait")
    mg.add_argument("--speeds", type=finite_list("--speeds"), default=None, metavar="V,V,...",
                    help="speeds to compare, m/s (default: every speed of the gaits file)")
    mg.add_argument("--criterion", choices=("cot", "score"), default=None,
                    help="cot: the cheapest mode that stays up and on speed (the default with --gaits); "
                         "score: the weighted score of stability, energy, speed and gait terms at one shared "
                         "gait (the default without --gaits)")
    ev.add_argument("--out", type=out_path, default=None, help="run folder (default results/<time>-<robot>)")
    ev.add_argument("--quiet", action="store_true", help="no progress output")
    ev.add_argument("--jobs", type=at_most(positive_int("--jobs"), "--jobs", MAX_JOBS), default=None,
                    help="video worker processes (default: one per core)")
    _cluster_flags(ev, "the scenario suite, one task per scenario and mode,")
    _sim_flags(ev)
    ev.set_defaults(func=cmd_evaluate)


def _bench(sub) -> None:
    bp = sub.add_parser("bench", help="measure the pipeline against the physics limit (open and closed loop), video "
                                         "cost, and what each study costs")
    bp.add_argument("--robot", default="quadruped")
    bp.add_argument("--scheduler", default=None,
                    help="with --suite: run the suite on the Dask scheduler at this address")
    bp.add_argument("--suite", action="store_true",
                    help="also time the full suite (evaluate --scenario all --no-video; minutes)")
    bp.add_argument("--scale", action="store_true",
                    help="also run the scenario suite and transitions on local clusters of 1 and 2 workers: "
                         "speed-up, tasks, busy share, same results (long)")
    bp.add_argument("--scale-modes", default=None, metavar="MODES",
                    help="with --scale: the modes of both studies (default: the paper's 8)")
    bp.add_argument("--json", action="store_true", help="print one JSON object")
    bp.add_argument("--steps", type=at_most(positive_int("--steps"), "--steps", MAX_BENCH_STEPS), default=1000,
                    help="control steps per run (1000 = 10 s)")
    bp.add_argument("--sizes", default=None, help="simulations at once, e.g. 1,8,32,128")
    bp.add_argument("--video-seconds", type=at_most(finite_float("--video-seconds"), "--video-seconds", MAX_SECONDS),
                    default=10.0)
    bp.add_argument("--closed-loop-sims", default="32,128",
                    help="simulations at once of the closed-loop measurement (a speed loop reading the state every "
                         "control step), comma-separated; 0: off")
    bp.add_argument("--rounds", type=at_most(positive_int("--rounds"), "--rounds", MAX_BENCH_ROUNDS), default=5,
                    help="rounds of the alternating limit / pipeline measurement (5)")
    bp.add_argument("--commands", default="evaluate",
                    help="studies to time as a user waits for them, each at its defaults in a fresh process: "
                         "comma-separated of evaluate, suite, transitions, tune, drive; all; or none (evaluate)")
    bp.add_argument("--evaluate-seconds",
                    type=at_most(finite_float("--evaluate-seconds"), "--evaluate-seconds", MAX_SECONDS),
                    default=20.0, help="simulated seconds of the timed evaluate runs (20, its default)")
    bp.add_argument("--compare-jobs", type=at_most(nonneg_int("--compare-jobs"), "--compare-jobs", MAX_BENCH_ROUNDS),
                    default=0, help="pairs of evaluate --jobs 1 against the default jobs, side by side (0: off)")
    bp.set_defaults(func=cmd_bench)


def _sweep(sub) -> None:
    sw = sub.add_parser("sweep", help="evaluate the modes over a parameter grid (Dask); which mode wins where")
    sw.add_argument("--grid", type=Path, required=True, help="grid file (TOML: [fixed] and [sweep] tables)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)")
    sw.add_argument("--out", type=out_path, default=None, help="output folder (default results/sweep-<grid stem>)")
    sw.add_argument("--workers", type=int_at_least("--workers", 1), default=None,
                    help="local cluster worker processes (default: one per core)")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    add_config_flags(sw)
    sw.set_defaults(func=cmd_sweep)


def _robots(sub) -> None:
    rb = sub.add_parser("robots", help="list the known robots: mass, standing height, derived gains, origin")
    rb.add_argument("robot", nargs="*", help="registry names or description files (default: the registry)")
    rb.add_argument("--json", action="store_true", help="print JSON")
    rb.set_defaults(func=cmd_robots)


def _transitions(sub) -> None:
    tp = sub.add_parser("transitions", help="switch every ordered pair of modes in physics; relock, tilt, speed, energy")
    tp.add_argument("--robot", default=None, help=ROBOT_HELP)
    g = tp.add_argument_group("the study (shorthands for --set transitions.NAME=VALUE)")
    add_field_flags(g, TransitionsConfig, "transitions.")
    add_field_flags(tp, SimConfig, "", ["frequency_hz"])
    tp.add_argument("--out", type=out_path, default=None, help="output folder (default results/transitions-<robot>)")
    tp.add_argument("--quiet", action="store_true", help="no progress output")
    _cluster_flags(tp, "each batch of runs")
    _sim_flags(tp)
    tp.set_defaults(func=cmd_transitions, config_keys=TRANSITIONS_KEYS)


def _drive(sub) -> None:
    dp = sub.add_parser("drive", help="a course (speed and ground): the energy-per-metre selector vs fixed modes, closed loop")
    dp.add_argument("--robot", default=None, help=ROBOT_HELP)
    g = dp.add_argument_group("the drive (shorthands for --set drive.NAME=VALUE)")
    add_field_flags(g, DriveConfig, "drive.")
    dp.add_argument("--no-video", action="store_true", help="skip the video")
    dp.add_argument("--out", type=out_path, default=None, help="run folder (default results/drive-<time>-<robot>)")
    dp.add_argument("--quiet", action="store_true", help="no progress output")
    _cluster_flags(dp, "each controller with all its seeds")
    _sim_flags(dp)
    dp.set_defaults(func=cmd_drive, config_keys=DRIVE_KEYS)


def _tune(sub) -> None:
    tp = sub.add_parser("tune", help="search each mode's gait of least CoT at each target speed (CMA-ES); gaits.toml")
    tp.add_argument("--robot", default=None, help=ROBOT_HELP)
    g = tp.add_argument_group("the search (shorthands for --set tune.NAME=VALUE)")
    add_field_flags(g, TuneConfig, "tune.")
    add_field_flags(tp, SimConfig, "", ["frequency_hz"], helps={"frequency_hz": "the pilot's gait frequency, Hz"})
    tp.add_argument("--out", type=out_path, default=None, help="output folder (default results/tune-<robot>)")
    tp.add_argument("--quiet", action="store_true", help="no progress output")
    _cluster_flags(tp, "each population")
    _sim_flags(tp)
    tp.set_defaults(func=cmd_tune, config_keys=TUNE_KEYS)


def _cluster_flags(p, what: str) -> None:
    g = p.add_argument_group("on a cluster (the results are the same as run here)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help=f"run {what} as tasks on this Dask scheduler (tcp://host:8786)")
    g.add_argument("--workers", type=at_most(positive_int("--workers"), "--workers", MAX_JOBS), default=None,
                   help=f"run {what} on a local Dask cluster of this many single-thread worker processes")


def _paper(sub) -> None:
    r = sub.add_parser("paper", help="reproduce the paper's tables and figures into a folder")
    r.add_argument("--out", type=out_path, default=Path("results/paper"))
    add_cpg_flags(r)
    r.set_defaults(func=cmd_paper)


ROBOT_HELP = "registry name (cpg-mj robots) or description file .toml (default: quadruped)"


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except CpgMjError as e:
        print(f"cpg-mj: error: {_one_line(e)}", file=sys.stderr)
        return getattr(e, "exit_status", EXIT_USAGE)
    except MemoryError:
        print("cpg-mj: error: out of memory: ask for a shorter run or fewer seeds", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("cpg-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
    except RecursionError:
        print("cpg-mj: error: input nested too deeply", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:  # a full disk, a folder where a file should go, ... while writing
        where = f"{e.filename}: " if e.filename else ""
        print(f"cpg-mj: error: {_one_line(where + (e.strerror or str(e)))}", file=sys.stderr)
        return EXIT_OS


EXIT_OS = 1
"""Exit status of an operating-system error (disk full, permission) met during the work."""


def _one_line(e) -> str:
    return io.shorten(str(e), 400)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
