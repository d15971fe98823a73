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
import dataclasses
import json
import logging
import sys
from pathlib import Path

from cpg_mj.metrics.measures import DEFAULT_SETTLE_S, detect_fall
from cpg_mj.network.constraints import PAPER_CONSTRAINTS, enumerate_modes, load_constraints
from cpg_mj.network.cpg import run_network
from cpg_mj.network.modes import parse_mode
from cpg_mj.network.params import DEAD_ZONES, CPGParams
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.robots.describe import REGISTRY, describe_robot
from cpg_mj.robots.spec import get_robot
from cpg_mj.scale import bench, sweep
from cpg_mj.selection import config
from cpg_mj.selection.config import MAX_SEEDS, EvalConfig, parse_number
from cpg_mj.selection.evaluation import (
    SATURATION_WARNING,
    Progress,
    is_simulation_failure,
    nothing_selectable,
    run_evaluation,
)
from cpg_mj.selection.scoring import load_scenario_weights, load_weights
from cpg_mj.sim.simulation import MAX_FREQUENCY_HZ, MAX_SECONDS
from cpg_mj.sim.simulation import simulate as sim_simulate
from cpg_mj.studies import drive as dr
from cpg_mj.studies import report
from cpg_mj.studies import transitions as tr
from cpg_mj.studies.paper import reproduce
from cpg_mj.studies.scenarios import robustness_table, selection_lines
from cpg_mj.studies.speedrange import speed_table
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.version import VERSION as __version__

EXIT_USAGE = 2

MAX_SEED = 2**63 - 1
"""Seeds are stored as int64 in recordings; a larger one would become a pickled object."""
MAX_SIGNAL_STEPS = 10**6
MAX_BENCH_STEPS = 20000
MAX_BENCH_SIZE = 1024
MAX_JOBS = 256
MAX_BENCH_ROUNDS = 50


class _Parser(argparse.ArgumentParser):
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


def _positive_int(name):
    return int_at_least(name, 1)


def _nonneg_int(name):
    return int_at_least(name, 0)


def _finite_float(name, positive=True):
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


def _at_most(parse, name, hi):
    """Wrap an argparse type so that values above ``hi`` are refused before any work."""

    def check(text):
        v = parse(text)
        if v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text}")
        return v

    return check


# ----------------------------------------------------------------------------- shared flags
_CPG_FLAGS = (("A", "A", "amplitude parameter, output 2A (0.5)"), ("B", "B", "natural frequency (1)"),
              ("eps", "eps", "nonlinearity coefficient (0.2)"), ("k", "k", "phase-control gain (1)"),
              ("dt", "dt", "RK4 step, network time (0.1)"),
              ("dead_zone_width", "dead-zone-width", "dead-zone threshold (0.3)"),
              ("tau", "tau", "fix tau instead of measuring it (eq. 6)"))
_MAPPING_FLAGS = (("hip_amplitude", "hip swing amplitude, rad"), ("knee_lift", "knee lift at mid-swing, rad"),
                  ("duty_factor", "fraction of the cycle a foot is down"))


def _add_cpg_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("CPG parameters (paper defaults; shorthands for --set cpg.NAME=VALUE)")
    for field, flag, text in _CPG_FLAGS:
        g.add_argument(f"--{flag}", dest=f"cpg_{field}", default=None, metavar="X", help=text)
    g.add_argument("--dead-zone", dest="cpg_dead_zone", choices=DEAD_ZONES, default=None,
                   help="b_i dead-zone reading (upper)")


def _add_mapping_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("leg mapping (default: the robot's own; shorthands for --set mapping.NAME=VALUE)")
    for field, text in _MAPPING_FLAGS:
        g.add_argument(f"--{field.replace('_', '-')}", dest=f"mapping_{field}", default=None, metavar="X",
                       help=text)


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("configuration (see README: the configuration)")
    g.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="configuration file (TOML): any setting by its dotted key")
    g.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                   help="one setting, e.g. --set cpg.A=0.6 --set mapping.knee_lift=0.5 (repeatable)")


def _flag_settings(args) -> dict:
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
    flags = _flag_settings(args)
    both = sorted(set(sets) & set(flags))
    if both:
        raise config.ConfigError(f"{both[0]} is given both by --set and by its own flag")
    settings.update(sets)
    settings.update(flags)
    return settings


def _cpg_params(args) -> CPGParams:
    changes = {k[4:]: v for k, v in _flag_settings(args).items() if k.startswith("cpg.")}
    return dataclasses.replace(CPGParams(), **changes)


# --------------------------------------------------------------------------- commands
def cmd_modes(args) -> int:
    if args.constraints:
        n, cons = load_constraints(args.constraints)
    else:
        n, cons = 4, PAPER_CONSTRAINTS
    modes = enumerate_modes(n, cons)
    if args.json:
        print(json.dumps([
            {"name": m.name, "c": list(m.flat), "targets": list(m.targets),
             "intended_lags": [None if x != x else x for x in m.intended_lags.tolist()]}
            for m in modes
        ]))
    else:
        print(f"{len(modes)} of 3^{2 * n} transition matrices satisfy {len(cons)} constraints:")
        for m in modes:
            lags = " ".join("  -" if x != x else f"{x:.2f}" for x in m.intended_lags)
            print(f"  {m.name:8s} {str(list(m.flat)):32s} lags {lags}")
    return 0


def cmd_signals(args) -> int:
    out = io.check_writable(args.out)
    params = _cpg_params(args)
    sched = parse_schedule(args.schedule)
    if sched.n != params.n:
        raise CpgMjError(f"schedule modes have {sched.n} CPGs but the initial state has {params.n}")
    for s in sched.switch_steps():
        if s >= args.steps:
            raise CpgMjError(f"schedule switch at step {s} is beyond --steps {args.steps}")
    rec = run_network(params, sched, args.steps)
    keep = {k: rec[k] for k in ("t", "x", "b", "x_r", "dx_r", "v", "X", "time", "mode_index", "tau")}
    io.save_npz(out, **keep)
    print(f"wrote {out}: {args.steps} steps, n = {params.n}, schedule {sched}")
    return 0


def cmd_paper(args) -> int:
    reproduce(args.out, _cpg_params(args))
    return 0


def cmd_simulate(args) -> int:
    out = io.check_writable(args.out)
    sim = config.apply_sim(None, settings_from_args(args))
    sched = Schedule.constant(parse_mode(args.mode)) if args.mode else parse_schedule(args.schedule)
    rec = sim_simulate(sim, [sched], [args.seed], batched=not args.single)[0]
    io.save_recording(out, rec)
    fell_at, reason = detect_fall(rec, rec.standing_height)
    dx = rec["torso_pos"][-1, 0] - rec["torso_pos"][0, 0]
    state = "upright throughout" if fell_at is None else \
        f"{'FAILED' if is_simulation_failure(reason) else 'FELL'} at {fell_at:.2f} s: {reason}"
    print(f"{rec.robot} {sched} seed {args.seed}: {sim.seconds:g} s, {state}; "
          f"forward {dx:+.3f} m ({dx / sim.seconds:+.3f} m/s). Wrote {out}")
    return 0 if fell_at is None else 1


def eval_config_from_args(args) -> EvalConfig:
    """The EvalConfig of ``cpg-mj evaluate``'s flags (weights file included)."""
    settings = settings_from_args(args)
    if args.weights:
        if any(k.startswith("weights.") for k in settings):
            raise config.ConfigError("give the weights either by --weights FILE or by weights.* settings")
        settings["weights"] = load_weights(args.weights)

        sw = load_scenario_weights(args.weights)
        if sw:
            settings["scenario_weights"] = [list(x) for x in sw]
    if getattr(args, "scenario", None):
        settings["scenarios"] = list(args.scenario)
    return config.apply(None, settings)


def cmd_evaluate(args) -> int:
    cfg = eval_config_from_args(args)
    out = report.default_run_dir(cfg) if args.out is None else args.out
    io.check_dir_creatable(out)
    report.check_run_dir(out)  # a non-empty folder that is not a previous run: refused now
    res = run_evaluation(cfg, progress=not args.quiet)
    folder = report.write_run(res, out, video=not args.no_video, progress=not args.quiet, jobs=args.jobs)
    print(report.ranking_table(res.table))
    sel = res.selection
    chosen = res.selected if res.selected is not None else "none (no mode stayed upright in every seed)"
    print(f"\nselected: {chosen}\n{sel.why}\npareto front (speed, CoT, stability): "
          f"{', '.join(res.pareto) or '(none)'}")
    if res.scenarios:

        print("\nrobustness (threshold [last held, first failed)):")
        print(robustness_table(res.scenarios))
        print(selection_lines(res.scenarios))
    if res.speed:

        print("\n" + speed_table(res.speed))
    print(f"run folder: {folder}")
    pinned = [f"{r['name']} {r['hip_saturation']:.0%}" for r in res.table if r["hip_saturation"] > SATURATION_WARNING]
    if pinned:
        print(f"cpg-mj: warning: hip targets pinned at their actuator limit for more than "
              f"{SATURATION_WARNING:.0%} of the run: {', '.join(pinned)} (lower --hip-amplitude)", file=sys.stderr)
    if nothing_selectable(res.table):
        print("cpg-mj: no mode stayed upright in every seed: nothing selected", file=sys.stderr)
        return 1
    return 0


def cmd_bench(args) -> int:
    try:
        sizes = tuple(int(x) for x in args.sizes.split(",") if x.strip()) if args.sizes is not None \
            else (1, 8, 32, 128)
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1 or max(sizes) > MAX_BENCH_SIZE:
        raise CpgMjError(f"--sizes must be integers from 1 to {MAX_BENCH_SIZE}, got {args.sizes!r}")
    names = [c.strip() for c in args.commands.split(",") if c.strip()] if args.commands != "none" else []
    unknown = [c for c in names if c not in bench.COMMANDS]
    if unknown or (not names and args.commands != "none"):
        raise CpgMjError(f"--commands must be a comma-separated list of {', '.join(bench.COMMANDS)}, or none; "
                         f"got {args.commands!r}")
    get_robot(args.robot)  # an unknown robot is refused before any measurement
    if args.scheduler and not args.suite:
        raise CpgMjError("--scheduler runs the --suite on a Dask cluster: give --suite too")
    if (names or args.compare_jobs) and args.evaluate_seconds < DEFAULT_SETTLE_S + 1.0:
        raise CpgMjError(f"--evaluate-seconds must be >= {DEFAULT_SETTLE_S + 1.0:g} (the settle time + 1 s), "
                         f"got {args.evaluate_seconds:g}")
    say = (lambda s: None) if args.json else (lambda s: print(s, flush=True))
    res = bench.run(args.robot, sizes, args.steps, args.video_seconds, say=say, rounds=args.rounds,
                    commands=tuple(names), evaluate_seconds=args.evaluate_seconds, compare_pairs=args.compare_jobs)
    if getattr(args, "suite", False):
        res.update(bench.suite_wall_time(args.robot, say=say, scheduler=args.scheduler))
    if args.json:
        print(json.dumps(res, indent=2))
    return 0


def cmd_robots(args) -> int:
    """``cpg-mj robots``: the known robots, their mass, standing height, gains, origin."""
    names = args.robot or list(REGISTRY)
    rows = [describe_robot(get_robot(n)) for n in names]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0

    def span(v, fmt):
        if v is None:
            return "-"
        lo, hi = v
        return fmt.format(lo) if abs(hi - lo) < 0.05 * max(abs(hi), 1e-9) else f"{fmt.format(lo)}-{fmt.format(hi)}"

    print("| robot | mass kg | standing height m | hip servo Hz / zeta | knee servo Hz / zeta | servos | model from |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['mass_kg']:.1f} | {r['standing_height_m']:.3f} | "
              f"{span(r['hip_hz'], '{:.1f}')} / {span(r['hip_zeta'], '{:.2f}')} | "
              f"{span(r['knee_hz'], '{:.1f}')} / {span(r['knee_zeta'], '{:.2f}')} | "
              f"{', '.join(r['servos'])} | {r['origin']} |")
    return 0


def cmd_sweep(args) -> int:
    """``cpg-mj sweep``: validate the grid (before any work), run it, print the summary."""
    if args.scheduler and args.workers:
        raise sweep.SweepError("--workers sizes the local cluster; with --scheduler the scheduler's workers are used")
    base = settings_from_args(args)
    grid = sweep.load_grid(args.grid, base=base)
    out = sweep.default_out(args.grid) if args.out is None else args.out
    if out.exists() and not out.is_dir():
        raise sweep.SweepError(f"--out {out} is a file, expected a folder")
    sweep.check_out(out)
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise sweep.SweepError('cpg-mj sweep needs Dask distributed: pip install "cpg-mj[sweep]"') from None
    logging.getLogger("distributed").setLevel(logging.ERROR)
    res = sweep.run_sweep(grid, out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    print(res.summary_text)
    print(f"{res.computed} point(s) computed, {res.skipped} reused, {res.wall_s:.1f} s; wrote {res.out}/"
          + ", ".join(sorted(str(Path(f).relative_to(res.out)) for f in res.files.values())))
    if res.failed:
        first = min(res.failed, key=lambda f: f["point"])
        print(f"cpg-mj: {len(res.failed)} of {len(res.grid.points)} sweep point(s) failed (status "
              f"{'failed' if len(res.failed) == len(res.grid.points) else 'partial'} in sweep.json); "
              f"first: point {first['point']}: {first['error']}", file=sys.stderr)
        return 1
    return 0


def cmd_transitions(args) -> int:
    """``cpg-mj transitions``: every ordered pair of modes switched in physics."""

    settings = settings_from_args(args)
    if "switch_blend_cycles" in settings or "seconds" in settings:
        key = "switch_blend_cycles" if "switch_blend_cycles" in settings else "seconds"
        raise config.ConfigError(f"transitions sets {key} itself: use --blend, --before and --after")
    sim = config.apply_sim(None, settings)
    modes = config.resolve_modes([m for m in args.modes.split(",")] if args.modes else None, "--modes")
    tc = tr.TransitionConfig(
        sim=sim, modes=modes, seeds=args.n_seeds, phases=args.phases, blend_cycles=args.blend,
        before_s=args.before, after_s=args.after, safe_cycles=args.safe_cycles,
    )
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in sim.robot_name)
    out = Path("results") / f"transitions-{name}" if args.out is None else args.out
    if str(out) in ("", "."):
        raise io.OutputError("--out must name a folder, got an empty name")
    if out.exists() and not out.is_dir():
        raise io.OutputError(f"--out {out} is a file, expected a folder")
    io.check_dir_creatable(out)

    bar = Progress(f"transitions: {tc.n_runs} runs", not args.quiet)
    res = tr.run_transitions(tc, progress=bar)
    bar.close()
    tr.write_transitions(res, out)
    print(tr.summary_text(res), end="")
    print(f"wrote {out}/: transitions.json, transitions.csv, runs.csv, heatmap_relock.png, "
          "heatmap_tilt.png, heatmap_falls.png, summary.txt")
    return 0


def cmd_drive(args) -> int:
    """``cpg-mj drive``: follow a commanded speed with the criterion-driven selector and baselines."""

    file_cmd = None
    if args.config:  # the configuration file may also hold the command (command = "0:0.1,...")
        data = io.read_toml(args.config, "config file", config.ConfigError)
        file_cmd = data.pop("command", None)
        if file_cmd is not None and not isinstance(file_cmd, str):
            raise dr.DriveError(f"config file {args.config}: command must be a string like {dr.DEFAULT_COMMAND!r}")
        base = config.flatten(data, f"config file {args.config}")
        for k, v in base.items():
            config.check_value(k, v, f"config file {args.config}:")
        args.config = None
        settings = settings_from_args(args)
        settings = {**base, **settings}
    else:
        settings = settings_from_args(args)
    cmd = dr.parse_command(args.command if args.command is not None else (file_cmd or dr.DEFAULT_COMMAND))
    thresholds = tuple(float(parse_number(x, "--thresholds")) for x in args.thresholds.split(","))
    if len(thresholds) != 2:
        raise dr.DriveError(f"--thresholds needs two speeds V1,V2, got {args.thresholds!r}")
    dr.check_settings(args.dwell, args.hysteresis, args.max_rate, thresholds)
    if "seconds" not in settings:
        settings["seconds"] = max(cmd.times[-1] + 15.0, 10.0)
    sim = config.apply_sim(None, settings)
    if cmd.times[-1] >= sim.seconds:
        raise dr.DriveError(f"the command's last entry ({cmd.times[-1]:g} s) is not before the end of the run "
                            f"({sim.seconds:g} s)")
    modes = config.resolve_modes(args.modes.split(",") if args.modes else None, "--modes")
    dr.check_size((len(modes) + 2) * args.n_seeds, sim.steps)
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in sim.robot_name)
    trans = args.transitions
    if trans is None:
        trans = Path("results") / f"transitions-{name}" / "transitions.json"
        if not trans.exists():
            raise dr.DriveError(f"no transitions measured: run `cpg-mj transitions` first (looked for {trans}) "
                                "or pass --transitions FILE")
    safe = dr.load_safe_pairs(trans, args.style)
    if args.style == "blend":  # switch the way the safe pairs were measured
        blend = io.read_json(trans, "transitions file", dr.DriveError).get("settings", {}).get("blend_cycles")
        if not isinstance(blend, (int, float)) or not blend > 0:
            raise dr.DriveError(f"transitions file {trans} holds no blend_cycles setting")
        sim = dataclasses.replace(sim, switch_blend_cycles=float(blend))
    out = report.default_run_dir(EvalConfig(sim=sim)).with_name(
        "drive-" + report.default_run_dir(EvalConfig(sim=sim)).name) if args.out is None else args.out
    if str(out) in ("", "."):
        raise io.OutputError("--out must name a folder, got an empty name")
    if out.exists() and not out.is_dir():
        raise io.OutputError(f"--out {out} is a file, expected a folder")
    io.check_dir_creatable(out)
    if args.speed_table:
        st = args.speed_table / "speed_table.json" if args.speed_table.is_dir() else args.speed_table
        table = dr.SpeedTable.from_dict(io.read_json(st, "speed table", dr.DriveError), str(st))
    else:
        freqs = tuple(float(parse_number(x, "--frequencies")) for x in args.frequencies.split(","))
        for f in freqs:
            if not 0 < f <= MAX_FREQUENCY_HZ:
                raise dr.DriveError(f"--frequencies must be in (0, {MAX_FREQUENCY_HZ:g}] Hz, got {f:g}")
        if len(set(freqs)) < 2:
            raise dr.DriveError("--frequencies needs at least two different frequencies")
        if not args.quiet:
            print(f"measuring the speed table: {len(modes)} modes x {len(freqs)} frequencies", file=sys.stderr)
        table = dr.speed_table(sim, modes, freqs)
    dr.check_reachable(cmd, table)
    res = dr.run_drive(sim, cmd, table, modes, safe, seeds=list(range(args.n_seeds)),
                       thresholds=thresholds, dwell_s=args.dwell, hysteresis=args.hysteresis,
                       max_rate_hz_s=args.max_rate)
    run_settings = {"transitions": str(trans), "style": args.style, "dwell_s": args.dwell,
                    "hysteresis": args.hysteresis, "max_rate_hz_s": args.max_rate, "thresholds": list(thresholds),
                    "seeds": args.n_seeds, "safe_pairs": sorted(f"{a}->{b}" for a, b in safe)}
    folder = dr.write_drive(res, cmd, table, sim, out, run_settings, video=not args.no_video,
                            say=lambda m: print(m, file=sys.stderr))
    agg = dr.aggregate_metrics(res["metrics"])
    print(dr.controllers_text(agg))
    sw = [(k * sim.control_dt, res["plans"][0].modes[k]) for k in range(1, sim.steps)
          if res["plans"][0].modes[k] != res["plans"][0].modes[k - 1]]
    print(f"selector: starts in {res['plans'][0].modes[0]}, switches " +
          (", ".join(f"to {m} at {t:.2f} s" for t, m in sw) or "never"))
    print(f"run folder: {folder}")
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cpg-mj", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"cpg-mj {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    m = sub.add_parser("modes", help="list the modes that satisfy the designer constraints")
    m.add_argument("--json", action="store_true", help="print JSON")
    m.add_argument("--constraints", type=Path, help="constraints file (TOML); default: the paper's")
    m.set_defaults(func=cmd_modes)

    s = sub.add_parser("signals", help="integrate the bare network through a schedule")
    s.add_argument("--schedule", required=True, help='e.g. "0:bound,1500:mode4,2000:trot"')
    s.add_argument("--steps", type=_at_most(_positive_int("--steps"), "--steps", MAX_SIGNAL_STEPS), required=True)
    s.add_argument("--out", type=out_path, required=True, help="output .npz")
    _add_cpg_flags(s)
    s.set_defaults(func=cmd_signals)

    seconds = _at_most(_finite_float("--seconds"), "--seconds", MAX_SECONDS)
    frequency = _at_most(_finite_float("--frequency"), "--frequency", MAX_FREQUENCY_HZ)

    sim = sub.add_parser("simulate", help="drive a MuJoCo quadruped with the network; record a run")
    sim.add_argument("--robot", default=None, help="registry name (cpg-mj robots) or description file .toml (quadruped)")
    which = sim.add_mutually_exclusive_group(required=True)
    which.add_argument("--mode", help="mode name (cpg-mj modes) or literal matrix")
    which.add_argument("--schedule", help='switches in control steps, e.g. "0:bound,1500:mode4,2000:trot"')
    sim.add_argument("--seconds", type=seconds, default=None, help="simulated time, s (20)")
    sim.add_argument("--seed", type=_at_most(_nonneg_int("--seed"), "--seed", MAX_SEED), default=0)
    sim.add_argument("--frequency", type=frequency, default=None, help="gait frequency, Hz (2)")
    sim.add_argument("--single", action="store_true", help="use a plain MjData instead of mujoco.batch")
    sim.add_argument("--out", type=out_path, required=True, help="output .npz")
    _add_config_flags(sim)
    _add_mapping_flags(sim)
    _add_cpg_flags(sim)
    sim.set_defaults(func=cmd_simulate)

    ev = sub.add_parser("evaluate", help="main job: run, score and rank the modes; write a run folder")
    ev.add_argument("--robot", default=None, help="registry name (cpg-mj robots) or description file .toml (quadruped)")
    ev.add_argument("--seconds", type=seconds, default=None, help="simulated time per run, s (20)")
    ev.add_argument("--seeds", type=_at_most(_positive_int("--seeds"), "--seeds", MAX_SEEDS), default=None,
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
    ev.add_argument("--jobs", type=_at_most(_positive_int("--jobs"), "--jobs", MAX_JOBS), default=None,
                    help="video worker processes (default: one per core)")
    _add_config_flags(ev)
    _add_mapping_flags(ev)
    _add_cpg_flags(ev)
    ev.set_defaults(func=cmd_evaluate)

    bp = sub.add_parser("bench", help="measure the pipeline against the physics limit, and video cost")
    bp.add_argument("--robot", default="quadruped")
    bp.add_argument("--scheduler", default=None,
                    help="with --suite: run the suite on the Dask scheduler at this address")
    bp.add_argument("--suite", action="store_true",
                    help="also time the full suite (evaluate --scenario all --no-video; minutes)")
    bp.add_argument("--json", action="store_true", help="print one JSON object")
    bp.add_argument("--steps", type=_at_most(_positive_int("--steps"), "--steps", MAX_BENCH_STEPS), default=1000,
                    help="control steps per run (1000 = 10 s)")
    bp.add_argument("--sizes", default=None, help="simulations at once, e.g. 1,8,32,128")
    bp.add_argument("--video-seconds", type=_at_most(_finite_float("--video-seconds"), "--video-seconds", MAX_SECONDS),
                    default=10.0)
    bp.add_argument("--rounds", type=_at_most(_positive_int("--rounds"), "--rounds", MAX_BENCH_ROUNDS), default=5,
                    help="rounds of the alternating limit / pipeline measurement (5)")
    bp.add_argument("--commands", default="evaluate",
                    help="commands to time as a user waits for them, comma-separated, or none (evaluate)")
    bp.add_argument("--evaluate-seconds",
                    type=_at_most(_finite_float("--evaluate-seconds"), "--evaluate-seconds", MAX_SECONDS),
                    default=20.0, help="simulated seconds of the timed evaluate runs (20, its default)")
    bp.add_argument("--compare-jobs", type=_at_most(_nonneg_int("--compare-jobs"), "--compare-jobs", MAX_BENCH_ROUNDS),
                    default=0, help="pairs of evaluate --jobs 1 against the default jobs, side by side (0: off)")
    bp.set_defaults(func=cmd_bench)

    sw = sub.add_parser("sweep", help="evaluate the modes over a parameter grid (Dask); which mode wins where")
    sw.add_argument("--grid", type=Path, required=True, help="grid file (TOML: [fixed] and [sweep] tables)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)")
    sw.add_argument("--out", type=out_path, default=None, help="output folder (default results/sweep-<grid stem>)")
    sw.add_argument("--workers", type=int_at_least("--workers", 1), default=None,
                    help="local cluster worker processes (default: one per core)")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    _add_config_flags(sw)
    sw.set_defaults(func=cmd_sweep)

    rb = sub.add_parser("robots", help="list the known robots: mass, standing height, derived gains, origin")
    rb.add_argument("robot", nargs="*", help="registry names or description files (default: the registry)")
    rb.add_argument("--json", action="store_true", help="print JSON")
    rb.set_defaults(func=cmd_robots)

    tp = sub.add_parser("transitions", help="switch every ordered pair of modes in physics; relock, tilt, speed, energy")
    tp.add_argument("--robot", default=None, help="registry name or description file (quadruped)")
    tp.add_argument("--modes", default=None, help="comma-separated modes (default: the paper's 8)")
    tp.add_argument("--seeds", dest="n_seeds", type=_at_most(_positive_int("--seeds"), "--seeds", MAX_SEEDS),
                    default=3, help="seeds per pair and phase (3)")
    tp.add_argument("--phases", type=_at_most(_positive_int("--phases"), "--phases", 16), default=4,
                    help="switch phases per pair, equally spaced over the gait cycle (4)")
    tp.add_argument("--blend", type=_at_most(_finite_float("--blend"), "--blend", 10), default=0.5,
                    help="the smoothed style: blend c linearly over this many cycles (0.5)")
    tp.add_argument("--before", type=_at_most(_finite_float("--before"), "--before", 600), default=4.0,
                    help="seconds before the switch (4)")
    tp.add_argument("--after", type=_at_most(_finite_float("--after"), "--after", 600), default=8.0,
                    help="seconds observed after the switch (8)")
    tp.add_argument("--safe-cycles", type=_at_most(_finite_float("--safe-cycles"), "--safe-cycles", 1000),
                    default=5.0, help="a safe pair relocks within this many cycles in every run (5)")
    tp.add_argument("--frequency", type=frequency, default=None, help="gait frequency, Hz (2)")
    tp.add_argument("--out", type=out_path, default=None, help="output folder (default results/transitions-<robot>)")
    tp.add_argument("--quiet", action="store_true", help="no progress output")
    _add_config_flags(tp)
    _add_mapping_flags(tp)
    _add_cpg_flags(tp)
    tp.set_defaults(func=cmd_transitions)

    dp = sub.add_parser("drive", help="follow a commanded speed: criterion-driven mode selection vs baselines")
    dp.add_argument("--command", default=None, help='speed schedule, s:m/s (default "0:0.1,15:0.3,30:0.5")')
    dp.add_argument("--robot", default=None, help="registry name or description file (quadruped)")
    dp.add_argument("--modes", default=None, help="comma-separated modes (default: the paper's 8)")
    dp.add_argument("--seconds", type=seconds, default=None, help="run length, s (last command time + 15)")
    dp.add_argument("--seeds", dest="n_seeds", type=_at_most(_positive_int("--seeds"), "--seeds", MAX_SEEDS),
                    default=1, help="seeds per controller (1)")
    dp.add_argument("--transitions", type=Path, default=None,
                    help="transitions.json of `cpg-mj transitions` (default results/transitions-<robot>/)")
    dp.add_argument("--style", choices=("instant", "blend"), default="instant",
                    help="which switch style's safe pairs to use (instant: the switch the drive makes)")
    dp.add_argument("--speed-table", type=Path, default=None,
                    help="speed_table.json, or the folder of an earlier drive run holding one")
    dp.add_argument("--frequencies", default="1.0,1.5,2.0,2.5,3.0,3.5", help="speed table frequencies, Hz")
    dp.add_argument("--dwell", type=_at_most(_finite_float("--dwell", positive=False), "--dwell", 3600),
                    default=3.0, help="minimum time between switches, s (3)")
    dp.add_argument("--hysteresis", type=_finite_float("--hysteresis", positive=False), default=0.01,
                    help="criterion margin a new mode must win by (0.01)")
    dp.add_argument("--max-rate", type=_finite_float("--max-rate"), default=1.0,
                    help="fastest gait-frequency change, Hz/s (1)")
    dp.add_argument("--thresholds", default="0.2,0.45", help="threshold switcher: walk < V1 <= trot < V2 <= gallop")
    dp.add_argument("--no-video", action="store_true", help="skip the video")
    dp.add_argument("--out", type=out_path, default=None, help="run folder (default results/drive-<time>-<robot>)")
    dp.add_argument("--quiet", action="store_true", help="no progress output")
    _add_config_flags(dp)
    _add_mapping_flags(dp)
    _add_cpg_flags(dp)
    dp.set_defaults(func=cmd_drive)

    r = sub.add_parser("paper", help="reproduce the paper's tables and figures into a folder")
    r.add_argument("--out", type=out_path, default=Path("results/paper"))
    _add_cpg_flags(r)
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
