"""The commands of ``cpg-mj``: each parses nothing, takes the parsed arguments, calls the
package, prints, and returns an exit code."""


from __future__ import annotations

import contextlib
import json
import logging
import sys
from pathlib import Path

from cpg_mj.api import make_config
from cpg_mj.cli.options import (
    MAX_BENCH_SIZE,
    cpg_params_from_args,
    settings_from_args,
)
from cpg_mj.metrics.physics import DEFAULT_SETTLE_S, detect_fall
from cpg_mj.metrics.slip import HEAVY_SLIP_RATIO
from cpg_mj.network.constraints import PAPER_CONSTRAINTS, enumerate_modes, load_constraints
from cpg_mj.network.cpg import run_network
from cpg_mj.network.modes import parse_mode
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.output import render
from cpg_mj.output.provenance import config_hash
from cpg_mj.output.runfolder import MANIFEST, TOOL
from cpg_mj.robots.registry import REGISTRY, describe_robot, get_robot, model_status
from cpg_mj.scale import bench, scaling, sweep
from cpg_mj.scale.cluster import task_mapper
from cpg_mj.selection import config
from cpg_mj.selection.config import EvalConfig
from cpg_mj.selection.evaluation import SATURATION_WARNING, Progress, is_simulation_failure, nothing_selectable
from cpg_mj.selection.scoring import load_scenario_weights, load_weights
from cpg_mj.sim.simulation import simulate as sim_simulate
from cpg_mj.studies import drive as dr
from cpg_mj.studies import drive_report, matched, report, tune
from cpg_mj.studies import transitions as tr
from cpg_mj.studies.evaluate import run_evaluation
from cpg_mj.studies.gaits import read_gaits
from cpg_mj.studies.paper import reproduce
from cpg_mj.studies.scenarios import robustness_table, selection_lines
from cpg_mj.studies.speedrange import speed_table
from cpg_mj.studies.tune_config import tune_config
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError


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
    out = io.check_writable(args.out, ours=("t", "x", "mode_index", "tau"))
    params = cpg_params_from_args(args)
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
    reproduce(args.out, cpg_params_from_args(args))
    return 0


def cmd_simulate(args) -> int:
    out = io.check_writable(args.out, ours=("t", "qpos", "torso_pos"))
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
    return make_config(**settings)  # the API's path: the CLI and Python cannot drift apart


def cmd_evaluate(args) -> int:
    if args.gaits is not None or args.speeds is not None or args.criterion == "cot":
        return cmd_matched(args)
    cfg = eval_config_from_args(args)
    out = report.default_run_dir(cfg) if args.out is None else args.out
    io.check_dir_creatable(out)
    report.check_run_dir(out, "evaluate")  # a non-empty folder that is not a previous run: refused now
    if (args.scheduler or args.workers) and not cfg.scenarios:
        raise config.ConfigError("--scheduler and --workers run the scenario suite on a cluster: add --scenario")
    with cluster(args, out=Path(out), kind="evaluate", study=cfg) as map_tasks:
        res = run_evaluation(cfg, progress=not args.quiet, map_tasks=map_tasks)
        folder = report.write_run(res, out, video=not args.no_video, progress=not args.quiet, jobs=args.jobs)
    print(report.ranking_table(res.table))
    sel = res.selection
    chosen = ("none (no mode stayed upright in every seed)" if res.selected is None
              else res.selected + report.tie_text(res.selected, res.tie))  # a tie is a tie, as index.html says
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
    slipping = [f"{r['name']} {r['slip_ratio']:.2f}" for r in res.table if r["slip_ratio"] > HEAVY_SLIP_RATIO]
    if slipping:
        print(f"cpg-mj: warning: the feet slide heavily (slip ratio above {HEAVY_SLIP_RATIO:g}: the loaded feet "
              f"slide at that fraction of the body's speed): {', '.join(slipping)}", file=sys.stderr)
    if nothing_selectable(res.table):
        print("cpg-mj: no mode stayed upright in every seed: nothing selected", file=sys.stderr)
        return 1
    return 0


def cmd_matched(args) -> int:
    """``cpg-mj evaluate --gaits FILE [--speeds ...]``: every mode with its own gait, at matched speeds."""
    if args.gaits is None:
        raise config.ConfigError("--speeds and --criterion cot compare modes at matched speeds: give --gaits FILE "
                                 "(cpg-mj tune writes one)")
    if args.criterion == "score":
        raise config.ConfigError("--criterion score ranks the modes at one shared gait by a weighted score; with "
                                 "--gaits the criterion is CoT at matched speed (drop --criterion or --gaits)")
    if args.scenario or args.weights or args.constraints:
        raise config.ConfigError("--gaits compares CoT at matched speeds on flat ground: --scenario, --weights "
                                 "and --constraints belong to the scored evaluation")
    settings = settings_from_args(args)
    seeds = settings.pop("seeds", matched.MIN_SEEDS)
    cfg = make_config(**settings)
    table = read_gaits(args.gaits, cfg.sim.robot.mapping)
    mc = matched.MatchedConfig(sim=cfg.sim, gaits=table, speeds=args.speeds or (), seeds=seeds)
    default = report.default_run_dir(cfg)
    out = _out_folder(default.with_name("matched-" + default.name) if args.out is None else args.out, "matched")
    if not args.quiet:
        print(f"matched speeds: {len(mc.cells())} mode x speed cells x {mc.seeds} seeds", file=sys.stderr)
    res = matched.run_matched(mc)
    video = not args.no_video and render.gl_problem() is None
    matched.write_matched(res, out, video=video)
    print(matched.table_text(res), end="")
    print(f"run folder: {out}")
    return 0 if any(sp["selection"]["selected"] for sp in res["speeds"]) else 1


def cmd_tune(args) -> int:
    """``cpg-mj tune``: each mode's gait of least CoT at each target speed."""
    tc = tune_config(settings_from_args(args))
    default = Path("results") / f"tune-{io.file_name_part(tc.sim.robot_name)}"
    out = _out_folder(default if args.out is None else args.out, "tune")
    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr))
    say(f"tune: {len(tc.modes)} modes x {len(tc.speeds)} speeds, {tc.budget} evaluations each on {tc.seeds} "
        f"seeds: {tc.n_runs} runs of {tc.run_s:g} s")
    bar = Progress(f"tune: {tc.generations} generations", not args.quiet)
    with cluster(args, say, out=out, kind="tune", study=tc) as map_tasks:
        res = tune.run_tune(tc, progress=bar, map_tasks=map_tasks)
        bar.close()
        tune.write_tune(res, out)
    print(tune.summary_text(res), end="")
    print(f"wrote {out}/: " + ", ".join(tune.TUNE_FILES))
    return 0


def _sizes(text: str, flag: str, off: bool = False) -> tuple:
    """A comma-separated list of simulation counts (``--sizes``, ``--closed-loop-sims``);
    with ``off``, ``0`` alone gives ()."""
    if off and text.strip() == "0":
        return ()
    try:
        sizes = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1 or max(sizes) > MAX_BENCH_SIZE:
        raise CpgMjError(f"{flag} must be integers from 1 to {MAX_BENCH_SIZE}" + (", or 0 (off);" if off else ",")
                         + f" got {text!r}")
    return sizes


def cmd_bench(args) -> int:
    sizes = _sizes(args.sizes, "--sizes") if args.sizes is not None else (1, 8, 32, 128)
    closed = _sizes(args.closed_loop_sims, "--closed-loop-sims", off=True)
    names = (list(bench.STUDY_COMMANDS) if args.commands == "all" else
             [c.strip() for c in args.commands.split(",") if c.strip()] if args.commands != "none" else [])
    unknown = [c for c in names if c not in bench.COMMANDS]
    if unknown or (not names and args.commands != "none"):
        raise CpgMjError(f"--commands must be a comma-separated list of {', '.join(bench.COMMANDS)}, all, or none; "
                         f"got {args.commands!r}")
    robot = get_robot(args.robot)  # resolved once: an unknown robot is refused before any measurement
    if args.scale_modes and not args.scale:
        raise CpgMjError("--scale-modes chooses the modes of --scale: give --scale too")
    scale_modes = (config.resolve_modes([m.strip() for m in args.scale_modes.split(",")], "--scale-modes")
                   if args.scale_modes else None)
    if args.scheduler and not args.suite:
        raise CpgMjError("--scheduler runs the --suite on a Dask cluster: give --suite too")
    if (names or args.compare_jobs) and args.evaluate_seconds < DEFAULT_SETTLE_S + 1.0:
        raise CpgMjError(f"--evaluate-seconds must be >= {DEFAULT_SETTLE_S + 1.0:g} (the settle time + 1 s), "
                         f"got {args.evaluate_seconds:g}")
    say = (lambda s: None) if args.json else (lambda s: print(s, flush=True))
    res = bench.run(robot, sizes, args.steps, args.video_seconds, say=say, rounds=args.rounds,
                    commands=tuple(names), evaluate_seconds=args.evaluate_seconds, compare_pairs=args.compare_jobs,
                    closed_loop_sims=closed)
    if getattr(args, "suite", False):
        res.update(bench.suite_wall_time(robot, say=say, scheduler=args.scheduler))
    if args.scale:
        res.update(scaling.scale(robot, scale_modes, say=say))
    if args.json:
        print(json.dumps(res, indent=2))
    return 0


def cmd_robots(args) -> int:
    """``cpg-mj robots``: the known robots, their mass, standing height, gains, origin."""
    names = args.robot or list(REGISTRY)
    rows = []
    for n in names:
        # a registered robot whose model is not installed is listed, not derived
        missing = model_status(n) if isinstance(n, str) and n in REGISTRY else None
        if missing is not None:
            rows.append({"name": n, "model": f"missing ({missing})", "origin": None})
        else:
            rows.append({**describe_robot(get_robot(n)), "model": "present"})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0

    def span(v, fmt):
        if v is None:
            return "-"
        lo, hi = v
        return fmt.format(lo) if abs(hi - lo) < 0.05 * max(abs(hi), 1e-9) else f"{fmt.format(lo)}-{fmt.format(hi)}"

    print("| robot | model | mass kg | standing height m | hip servo Hz / zeta | knee servo Hz / zeta | servos "
          "| model from |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["model"] != "present":
            print(f"| {r['name']} | {r['model']} | - | - | - | - | - | - |")
            continue
        print(f"| {r['name']} | present | {r['mass_kg']:.1f} | {r['standing_height_m']:.3f} | "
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


@contextlib.contextmanager
def cluster(args, say=None, out: Path | None = None, kind: str = "", study=None):
    """The ``map_tasks`` of ``--scheduler`` / ``--workers`` (a Dask cluster), or None.

    With ``out``, each finished task's result is kept in ``out`` until the study's files
    are written, so that the same study started again into ``out`` after it was killed
    runs only what had not finished (the folder is marked as this kind's run first)."""
    if not (getattr(args, "scheduler", None) or getattr(args, "workers", None)):
        yield None
        return
    if say is None:
        say = (lambda m: None) if getattr(args, "quiet", False) else (lambda m: print(m, file=sys.stderr))
    key = config_hash(study) if study is not None else ""
    if out is not None and not (out / MANIFEST).is_file():
        io.ensure_dir(out)
        io.write_json(out / MANIFEST, {"tool": TOOL, "kind": kind, "status": "running"})
    with task_mapper(args.scheduler, args.workers, say, store=out, key=key) as mapper:
        yield mapper
        if mapper.reused:
            say(f"resumed: {mapper.reused} finished tasks reused, {mapper.tasks} run")
    if out is not None:
        mapper.forget()


def _out_folder(out: Path, kind: str) -> Path:
    if str(out) in ("", "."):
        raise io.OutputError("--out must name a folder, got an empty name")
    if out.exists() and not out.is_dir():
        raise io.OutputError(f"--out {out} is a file, expected a folder")
    io.check_dir_creatable(out)
    report.check_run_dir(out, kind)  # another run's or a user's folder: refused before any work
    return out


def cmd_transitions(args) -> int:
    """``cpg-mj transitions``: every ordered pair of modes switched in physics."""
    tc = tr.transitions_config(settings_from_args(args))
    default = Path("results") / f"transitions-{io.file_name_part(tc.sim.robot_name)}"
    out = _out_folder(default if args.out is None else args.out, "transitions")
    bar = Progress(f"transitions: {tc.n_runs} runs", not args.quiet)
    with cluster(args, out=out, kind="transitions", study=tc) as map_tasks:
        res = tr.run_transitions(tc, progress=bar, map_tasks=map_tasks)
        bar.close()
        tr.write_transitions(res, out)
    print(tr.summary_text(res), end="")
    print(f"wrote {out}/: transitions.json, transitions.csv, runs.csv, heatmap_relock.png, "
          "heatmap_tilt.png, heatmap_falls.png, summary.txt")
    return 0


def cmd_drive(args) -> int:
    """``cpg-mj drive``: the energy-per-metre selector and its baselines on a course, closed loop."""
    dc = dr.drive_config(settings_from_args(args))
    course, data, ctrls = dr.prepare(dc)  # every input checked before any folder is made
    default = report.default_run_dir(EvalConfig(sim=dc.sim))
    out = _out_folder(default.with_name("drive-" + default.name) if args.out is None else args.out, "drive")
    say = None if args.quiet else (lambda m: print(m, file=sys.stderr))
    on_cluster = bool(args.scheduler or args.workers)
    bar = Progress(f"drive: {len(ctrls)} controllers" if on_cluster else "drive", not args.quiet,
                   unit="task" if on_cluster else "step")
    # the tasks' key: the configuration and what its course and data files held
    study = (dc, course.as_dict(), data.to_dict())
    with cluster(args, out=out, kind="drive", study=study) as map_tasks:
        res = dr.drive(dc, say=say, progress=bar, map_tasks=map_tasks)
        bar.close()
        folder = drive_report.write_drive(res, out, res["settings"], video=not args.no_video,
                                          say=lambda m: print(m, file=sys.stderr))
    agg = dr.aggregate_metrics(res["metrics"])
    print(drive_report.controllers_text(agg))
    print(drive_report.selector_text(res))
    s = dr.summary(agg)
    print(f"selector: {s['selector_falls']} falls, {s['selector_completed']}/{s['seeds']} completed; "
          f"beats every fixed mode that completes: {'yes' if s['beats_every_completing_fixed_mode'] else 'no'}; "
          f"against the best fixed mode ({s['best_fixed']}): {s['versus_best_fixed']}{drive_report.separate_text(s)}")
    print(drive_report.oracle_text(s["oracle"]))
    print(f"run folder: {folder}")
    return 0


# ----------------------------------------------------------------------------- parser
