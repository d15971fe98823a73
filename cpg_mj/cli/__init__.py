"""Command line: ``cpg-mj <command>`` (also ``python -m cpg_mj``).

A thin layer over the library: each command turns its flags into settings of the one
configuration (:mod:`cpg_mj.selection.config`; ``--config FILE.toml`` and ``--set KEY=VALUE`` on
simulate, evaluate and sweep, the other flags as shorthands for common keys), calls the
same functions a Python user calls, and prints. Every user error prints one line,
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
    add_mapping_flags,
    at_most,
    finite_float,
    int_at_least,
    nonneg_int,
    out_path,
    positive_int,
)
from cpg_mj.selection.config import MAX_SEEDS
from cpg_mj.sim.config import MAX_FREQUENCY_HZ, MAX_SECONDS
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.version import VERSION as __version__


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="cpg-mj", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"cpg-mj {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")
    sub.required = True

    m = sub.add_parser("modes", help="list the modes that satisfy the designer constraints")
    m.add_argument("--json", action="store_true", help="print JSON")
    m.add_argument("--constraints", type=Path, help="constraints file (TOML); default: the paper's")
    m.set_defaults(func=cmd_modes)

    s = sub.add_parser("signals", help="integrate the bare network through a schedule")
    s.add_argument("--schedule", required=True, help='e.g. "0:bound,1500:mode4,2000:trot"')
    s.add_argument("--steps", type=at_most(positive_int("--steps"), "--steps", MAX_SIGNAL_STEPS), required=True)
    s.add_argument("--out", type=out_path, required=True, help="output .npz")
    add_cpg_flags(s)
    s.set_defaults(func=cmd_signals)

    seconds = at_most(finite_float("--seconds"), "--seconds", MAX_SECONDS)
    frequency = at_most(finite_float("--frequency"), "--frequency", MAX_FREQUENCY_HZ)

    sim = sub.add_parser("simulate", help="drive a MuJoCo quadruped with the network; record a run")
    sim.add_argument("--robot", default=None, help="registry name (cpg-mj robots) or description file .toml (quadruped)")
    which = sim.add_mutually_exclusive_group(required=True)
    which.add_argument("--mode", help="mode name (cpg-mj modes) or literal matrix")
    which.add_argument("--schedule", help='switches in control steps, e.g. "0:bound,1500:mode4,2000:trot"')
    sim.add_argument("--seconds", type=seconds, default=None, help="simulated time, s (20)")
    sim.add_argument("--seed", type=at_most(nonneg_int("--seed"), "--seed", MAX_SEED), default=0)
    sim.add_argument("--frequency", type=frequency, default=None, help="gait frequency, Hz (2)")
    sim.add_argument("--single", action="store_true", help="use a plain MjData instead of mujoco.batch")
    sim.add_argument("--out", type=out_path, required=True, help="output .npz")
    add_config_flags(sim)
    add_mapping_flags(sim)
    add_cpg_flags(sim)
    sim.set_defaults(func=cmd_simulate)

    ev = sub.add_parser("evaluate", help="main job: run, score and rank the modes; write a run folder")
    ev.add_argument("--robot", default=None, help="registry name (cpg-mj robots) or description file .toml (quadruped)")
    ev.add_argument("--seconds", type=seconds, default=None, help="simulated time per run, s (20)")
    ev.add_argument("--seeds", type=at_most(positive_int("--seeds"), "--seeds", MAX_SEEDS), default=None,
                    help="seeds per mode (3)")
    ev.add_argument("--frequency", type=frequency, default=None, help="gait frequency, Hz (2)")
    ev.add_argument("--constraints", type=Path, default=None,
                    help="designer constraints file (TOML): evaluate the modes it admits (default: the paper's 8)")
    ev.add_argument("--weights", type=Path, default=None, help="TOML file of score weights")
    ev.add_argument("--no-video", action="store_true", help="skip videos and the contact sheet")
    ev.add_argument("--scenario", action="append", metavar="NAME",
                    help="also run a scenario: flat, push, friction, slope, rough, payload, or all "
                         "(all also sweeps the CoT-speed range); repeatable")
    ev.add_argument("--out", type=out_path, default=None, help="run folder (default results/<time>-<robot>)")
    ev.add_argument("--quiet", action="store_true", help="no progress output")
    ev.add_argument("--jobs", type=at_most(positive_int("--jobs"), "--jobs", MAX_JOBS), default=None,
                    help="video worker processes (default: one per core)")
    add_config_flags(ev)
    add_mapping_flags(ev)
    add_cpg_flags(ev)
    ev.set_defaults(func=cmd_evaluate)

    bp = sub.add_parser("bench", help="measure the pipeline against the physics limit, and video cost")
    bp.add_argument("--robot", default="quadruped")
    bp.add_argument("--scheduler", default=None,
                    help="with --suite: run the suite on the Dask scheduler at this address")
    bp.add_argument("--suite", action="store_true",
                    help="also time the full suite (evaluate --scenario all --no-video; minutes)")
    bp.add_argument("--json", action="store_true", help="print one JSON object")
    bp.add_argument("--steps", type=at_most(positive_int("--steps"), "--steps", MAX_BENCH_STEPS), default=1000,
                    help="control steps per run (1000 = 10 s)")
    bp.add_argument("--sizes", default=None, help="simulations at once, e.g. 1,8,32,128")
    bp.add_argument("--video-seconds", type=at_most(finite_float("--video-seconds"), "--video-seconds", MAX_SECONDS),
                    default=10.0)
    bp.add_argument("--rounds", type=at_most(positive_int("--rounds"), "--rounds", MAX_BENCH_ROUNDS), default=5,
                    help="rounds of the alternating limit / pipeline measurement (5)")
    bp.add_argument("--commands", default="evaluate",
                    help="commands to time as a user waits for them, comma-separated, or none (evaluate)")
    bp.add_argument("--evaluate-seconds",
                    type=at_most(finite_float("--evaluate-seconds"), "--evaluate-seconds", MAX_SECONDS),
                    default=20.0, help="simulated seconds of the timed evaluate runs (20, its default)")
    bp.add_argument("--compare-jobs", type=at_most(nonneg_int("--compare-jobs"), "--compare-jobs", MAX_BENCH_ROUNDS),
                    default=0, help="pairs of evaluate --jobs 1 against the default jobs, side by side (0: off)")
    bp.set_defaults(func=cmd_bench)

    sw = sub.add_parser("sweep", help="evaluate the modes over a parameter grid (Dask); which mode wins where")
    sw.add_argument("--grid", type=Path, required=True, help="grid file (TOML: [fixed] and [sweep] tables)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)")
    sw.add_argument("--out", type=out_path, default=None, help="output folder (default results/sweep-<grid stem>)")
    sw.add_argument("--workers", type=int_at_least("--workers", 1), default=None,
                    help="local cluster worker processes (default: one per core)")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    add_config_flags(sw)
    sw.set_defaults(func=cmd_sweep)

    rb = sub.add_parser("robots", help="list the known robots: mass, standing height, derived gains, origin")
    rb.add_argument("robot", nargs="*", help="registry names or description files (default: the registry)")
    rb.add_argument("--json", action="store_true", help="print JSON")
    rb.set_defaults(func=cmd_robots)

    tp = sub.add_parser("transitions", help="switch every ordered pair of modes in physics; relock, tilt, speed, energy")
    tp.add_argument("--robot", default=None, help="registry name or description file (quadruped)")
    tp.add_argument("--modes", default=None, help="comma-separated modes (default: the paper's 8)")
    tp.add_argument("--seeds", dest="n_seeds", type=at_most(positive_int("--seeds"), "--seeds", MAX_SEEDS),
                    default=3, help="seeds per pair and phase (3)")
    tp.add_argument("--phases", type=at_most(positive_int("--phases"), "--phases", 16), default=4,
                    help="switch phases per pair, equally spaced over the gait cycle (4)")
    tp.add_argument("--blend", type=at_most(finite_float("--blend"), "--blend", 10), default=0.5,
                    help="the smoothed style: blend c linearly over this many cycles (0.5)")
    tp.add_argument("--before", type=at_most(finite_float("--before"), "--before", 600), default=4.0,
                    help="seconds before the switch (4)")
    tp.add_argument("--after", type=at_most(finite_float("--after"), "--after", 600), default=8.0,
                    help="seconds observed after the switch (8)")
    tp.add_argument("--safe-cycles", type=at_most(finite_float("--safe-cycles"), "--safe-cycles", 1000),
                    default=5.0, help="a safe pair relocks within this many cycles in every run (5)")
    tp.add_argument("--frequency", type=frequency, default=None, help="gait frequency, Hz (2)")
    tp.add_argument("--out", type=out_path, default=None, help="output folder (default results/transitions-<robot>)")
    tp.add_argument("--quiet", action="store_true", help="no progress output")
    add_config_flags(tp)
    add_mapping_flags(tp)
    add_cpg_flags(tp)
    tp.set_defaults(func=cmd_transitions)

    dp = sub.add_parser("drive", help="follow a commanded speed: criterion-driven mode selection vs baselines")
    dp.add_argument("--command", default=None, help='speed schedule, s:m/s (default "0:0.1,15:0.3,30:0.5")')
    dp.add_argument("--robot", default=None, help="registry name or description file (quadruped)")
    dp.add_argument("--modes", default=None, help="comma-separated modes (default: the paper's 8)")
    dp.add_argument("--seconds", type=seconds, default=None, help="run length, s (last command time + 15)")
    dp.add_argument("--seeds", dest="n_seeds", type=at_most(positive_int("--seeds"), "--seeds", MAX_SEEDS),
                    default=1, help="seeds per controller (1)")
    dp.add_argument("--transitions", type=Path, default=None,
                    help="transitions.json of `cpg-mj transitions` (default results/transitions-<robot>/)")
    dp.add_argument("--style", choices=("instant", "blend"), default="instant",
                    help="which switch style's safe pairs to use (instant: the switch the drive makes)")
    dp.add_argument("--speed-table", type=Path, default=None,
                    help="speed_table.json, or the folder of an earlier drive run holding one")
    dp.add_argument("--frequencies", default="1.0,1.5,2.0,2.5,3.0,3.5", help="speed table frequencies, Hz")
    dp.add_argument("--dwell", type=at_most(finite_float("--dwell", positive=False), "--dwell", 3600),
                    default=3.0, help="minimum time between switches, s (3)")
    dp.add_argument("--hysteresis", type=finite_float("--hysteresis", positive=False), default=0.01,
                    help="criterion margin a new mode must win by (0.01)")
    dp.add_argument("--max-rate", type=finite_float("--max-rate"), default=1.0,
                    help="fastest gait-frequency change, Hz/s (1)")
    dp.add_argument("--thresholds", default="0.2,0.45", help="threshold switcher: walk < V1 <= trot < V2 <= gallop")
    dp.add_argument("--no-video", action="store_true", help="skip the video")
    dp.add_argument("--out", type=out_path, default=None, help="run folder (default results/drive-<time>-<robot>)")
    dp.add_argument("--quiet", action="store_true", help="no progress output")
    add_config_flags(dp)
    add_mapping_flags(dp)
    add_cpg_flags(dp)
    dp.set_defaults(func=cmd_drive)

    r = sub.add_parser("paper", help="reproduce the paper's tables and figures into a folder")
    r.add_argument("--out", type=out_path, default=Path("results/paper"))
    add_cpg_flags(r)
    r.set_defaults(func=cmd_paper)
    return p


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
