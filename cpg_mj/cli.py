"""Command line: ``cpg-mj <command>`` (also ``python -m cpg_mj``).

Every user error prints one line, ``cpg-mj: error: ...``, and exits with status 2; no
result file is left half-written (see :mod:`cpg_mj.io`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import CpgMjError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):  # noqa: D401 - argparse API
        where = self.prog.partition(" ")[2]
        raise CpgMjError(f"{where}: {message}" if where else message)


def _add_cpg_flags(p: argparse.ArgumentParser) -> None:
    from .params import DEAD_ZONES

    g = p.add_argument_group("CPG parameters (paper defaults)")
    g.add_argument("--A", type=str, default=None, help="amplitude parameter, output 2A (0.5)")
    g.add_argument("--B", type=str, default=None, help="natural frequency (1)")
    g.add_argument("--eps", type=str, default=None, help="nonlinearity coefficient (0.2)")
    g.add_argument("--k", type=str, default=None, help="phase-control gain (1)")
    g.add_argument("--dt", type=str, default=None, help="RK4 step, network time (0.1)")
    g.add_argument("--dead-zone", choices=DEAD_ZONES, default=None, help="b_i dead-zone reading (upper)")
    g.add_argument("--dead-zone-width", type=str, default=None, help="dead-zone threshold (0.3)")
    g.add_argument("--tau", type=str, default=None, help="fix tau instead of measuring it (eq. 6)")


def _add_mapping_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("leg mapping (default: the robot's own)")
    g.add_argument("--hip-amplitude", type=str, default=None, help="hip swing amplitude, rad")
    g.add_argument("--knee-lift", type=str, default=None, help="knee lift at mid-swing, rad")
    g.add_argument("--duty-factor", type=str, default=None, help="fraction of the cycle a foot is down")


def _mapping(args, robot):
    import dataclasses

    changes = {f: getattr(args, f) for f in ("hip_amplitude", "knee_lift", "duty_factor")
               if getattr(args, f) is not None}
    if not changes:
        return robot.mapping
    from .errors import ParameterError

    try:
        changes = {k: float(v) for k, v in changes.items()}
    except ValueError:
        raise ParameterError(f"leg mapping flags must be numbers, got {changes}") from None
    return dataclasses.replace(robot.mapping, **changes)


def _cpg_params(args):
    from .params import CPGParams

    changes = {}
    for flag, field in (("A", "A"), ("B", "B"), ("eps", "eps"), ("k", "k"), ("dt", "dt"),
                        ("dead_zone_width", "dead_zone_width"), ("tau", "tau")):
        v = getattr(args, flag)
        if v is not None:
            changes[field] = v
    if args.dead_zone is not None:
        changes["dead_zone"] = args.dead_zone
    return CPGParams(**changes)


def int_at_least(name: str, lo: int):
    """An argparse type: an integer >= ``lo``, else a one-line error naming the flag."""

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be >= {lo}, got {v}")
        return v

    return parse


def _positive_int(name):
    return int_at_least(name, 1)


# --------------------------------------------------------------------------- commands
def cmd_modes(args) -> int:
    from .constraints import PAPER_CONSTRAINTS, enumerate_modes, load_constraints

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
    from . import io
    from .cpg import run_network
    from .schedule import parse_schedule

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
    from .paper import reproduce

    reproduce(args.out, _cpg_params(args))
    return 0


def _finite_float(name, positive=True):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if v != v or v in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if positive and v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text}")
        return v

    return parse


def _nonneg_int(name):
    return int_at_least(name, 0)


def _at_most(parse, name, hi):
    """Wrap an argparse type so that values above ``hi`` are refused before any work."""

    def check(text):
        v = parse(text)
        if v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text}")
        return v

    return check


MAX_SECONDS = 3600.0
"""Longest run (simulated s): a recording is ~1 MB per 20 s, all kept in memory."""
MAX_FREQUENCY_HZ = 10.0
"""Fastest gait: at least 10 control steps (100 Hz) per gait cycle."""
MAX_SEED = 2**63 - 1
"""Seeds are stored as int64 in recordings; a larger one would become a pickled object."""
MAX_SEEDS = 100
MAX_SIGNAL_STEPS = 10**6
MAX_BENCH_STEPS = 20000
MAX_BENCH_SIZE = 1024


def cmd_simulate(args) -> int:
    from . import io
    from .metrics import detect_fall
    from .modes import parse_mode
    from .robots import get_robot
    from .schedule import Schedule, parse_schedule
    from .sim import SimConfig, save_recording, simulate

    out = io.check_writable(args.out)
    robot = get_robot(args.robot)
    cfg = SimConfig(robot=robot.name, seconds=args.seconds,
                    frequency_hz=args.frequency if args.frequency is not None else SimConfig.frequency_hz,
                    mapping=_mapping(args, robot), cpg=_cpg_params(args))
    sched = Schedule.constant(parse_mode(args.mode)) if args.mode else parse_schedule(args.schedule)
    rec = simulate(cfg, [sched], [args.seed], batched=not args.single)[0]
    save_recording(out, rec)
    fell_at, reason = detect_fall(rec, robot.standing_height)
    dx = rec["torso_pos"][-1, 0] - rec["torso_pos"][0, 0]
    state = "upright throughout" if fell_at is None else f"FELL at {fell_at:.2f} s: {reason}"
    print(f"{robot.name} {sched} seed {args.seed}: {cfg.seconds:g} s, {state}; "
          f"forward {dx:+.3f} m ({dx / cfg.seconds:+.3f} m/s). Wrote {out}")
    return 0 if fell_at is None else 1


def cmd_evaluate(args) -> int:
    from .evaluate import EvalConfig, evaluate
    from .robots import get_robot
    from .scoring import Weights, load_weights
    from .sim import SimConfig

    robot = get_robot(args.robot)
    weights = load_weights(args.weights) if args.weights else Weights()
    sim = SimConfig(robot=robot.name, seconds=args.seconds,
                    frequency_hz=args.frequency if args.frequency is not None else SimConfig.frequency_hz,
                    mapping=_mapping(args, robot), cpg=_cpg_params(args))
    cfg = EvalConfig(sim=sim, seeds=args.seeds, weights=weights, video=not args.no_video)
    evaluate(cfg, args.out, progress=not args.quiet)
    return 0


def cmd_bench(args) -> int:
    import json as _json

    from . import bench

    try:
        sizes = tuple(int(x) for x in args.sizes.split(",") if x.strip()) if args.sizes else (1, 8, 32, 128)
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1 or max(sizes) > MAX_BENCH_SIZE:
        raise CpgMjError(f"--sizes must be integers from 1 to {MAX_BENCH_SIZE}, got {args.sizes!r}")
    say = (lambda s: None) if args.json else (lambda s: print(s, flush=True))
    res = bench.run(args.robot, sizes, args.steps, args.video_seconds, say=say)
    if args.json:
        print(_json.dumps(res, indent=2))
    return 0


def cmd_robots(args) -> int:
    """``cpg-mj robots``: the known robots, their mass, standing height, gains, origin."""
    from .describe import REGISTRY, describe_robot
    from .robots import get_robot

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


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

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
    s.add_argument("--out", type=Path, required=True, help="output .npz")
    _add_cpg_flags(s)
    s.set_defaults(func=cmd_signals)

    sim = sub.add_parser("simulate", help="drive a MuJoCo quadruped with the network; record a run")
    sim.add_argument("--robot", default="quadruped", help="registry name (cpg-mj robots) or description file (.toml)")
    which = sim.add_mutually_exclusive_group(required=True)
    which.add_argument("--mode", help="mode name (cpg-mj modes) or literal matrix")
    which.add_argument("--schedule", help='switches in control steps, e.g. "0:bound,1500:mode4,2000:trot"')
    sim.add_argument("--seconds", type=_at_most(_finite_float("--seconds"), "--seconds", MAX_SECONDS), default=20.0)
    sim.add_argument("--seed", type=_at_most(_nonneg_int("--seed"), "--seed", MAX_SEED), default=0)
    sim.add_argument("--frequency", type=_at_most(_finite_float("--frequency"), "--frequency", MAX_FREQUENCY_HZ),
                     default=None, help="gait frequency, Hz (2)")
    sim.add_argument("--single", action="store_true", help="use a plain MjData instead of mujoco.batch")
    sim.add_argument("--out", type=Path, required=True, help="output .npz")
    _add_mapping_flags(sim)
    _add_cpg_flags(sim)
    sim.set_defaults(func=cmd_simulate)

    ev = sub.add_parser("evaluate", help="main job: run, score and rank all 8 modes; write a run folder")
    ev.add_argument("--robot", default="quadruped", help="registry name (cpg-mj robots) or description file (.toml)")
    ev.add_argument("--seconds", type=_at_most(_finite_float("--seconds"), "--seconds", MAX_SECONDS), default=20.0)
    ev.add_argument("--seeds", type=_at_most(_positive_int("--seeds"), "--seeds", MAX_SEEDS), default=3)
    ev.add_argument("--frequency", type=_at_most(_finite_float("--frequency"), "--frequency", MAX_FREQUENCY_HZ),
                    default=None, help="gait frequency, Hz (2)")
    ev.add_argument("--weights", type=Path, default=None, help="TOML file of score weights")
    ev.add_argument("--no-video", action="store_true", help="skip videos and the contact sheet")
    ev.add_argument("--out", type=Path, default=None, help="run folder (default results/<time>-<robot>)")
    ev.add_argument("--quiet", action="store_true", help="no progress output")
    _add_mapping_flags(ev)
    _add_cpg_flags(ev)
    ev.set_defaults(func=cmd_evaluate)

    bp = sub.add_parser("bench", help="measure the pipeline against the physics limit, and video cost")
    bp.add_argument("--robot", default="quadruped")
    bp.add_argument("--json", action="store_true", help="print one JSON object")
    bp.add_argument("--steps", type=_at_most(_positive_int("--steps"), "--steps", MAX_BENCH_STEPS), default=1000,
                    help="control steps per run (1000 = 10 s)")
    bp.add_argument("--sizes", default=None, help="simulations at once, e.g. 1,8,32,128")
    bp.add_argument("--video-seconds", type=_at_most(_finite_float("--video-seconds"), "--video-seconds", MAX_SECONDS),
                    default=10.0)
    bp.set_defaults(func=cmd_bench)

    rb = sub.add_parser("robots", help="list the known robots: mass, standing height, derived gains, origin")
    rb.add_argument("robot", nargs="*", help="registry names or description files (default: the registry)")
    rb.add_argument("--json", action="store_true", help="print JSON")
    rb.set_defaults(func=cmd_robots)

    from .sweep import add_parser as _add_sweep
    _add_sweep(sub)
    r = sub.add_parser("paper", help="reproduce the paper's tables and figures into a folder")
    r.add_argument("--out", type=Path, default=Path("results/paper"))
    _add_cpg_flags(r)
    r.set_defaults(func=cmd_paper)
    return p


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except CpgMjError as e:
        msg = " ".join(str(e).split())
        print(f"cpg-mj: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("cpg-mj: error: out of memory: ask for a shorter run or fewer seeds", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("cpg-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
