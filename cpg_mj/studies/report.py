"""The run folder of an evaluation: scores, recordings, plots, videos, a page, a manifest.

Layout (every file written atomically; ``manifest.json`` last, so a folder without it, or
whose manifest says otherwise, did not complete)::

    scores.json  scores.csv  index.html  manifest.json
    recordings/<mode>_seed<k>.npz      the `cpg-mj simulate` format
    plots/scores.png  plots/signals_<mode>.png  plots/gait_<mode>.png
    videos/<mode>.mp4  contact_sheet.png
"""

from __future__ import annotations

import csv
import datetime
import hashlib
import html
import io as _io
import sys
import time
from pathlib import Path

import numpy as np

from cpg_mj.metrics.physics import SPEED_DEFINITION, footfall
from cpg_mj.output import plots, render, videos
from cpg_mj.output.provenance import config_dict, config_hash, git_commit, model_hashes, versions
from cpg_mj.output.runfolder import (
    MANIFEST,
    TOOL,
    RunLock,
    check_run_dir,
    file_hashes,
    previous_run,
    replace_previous_run,
)
from cpg_mj.selection.terms import TERMS
from cpg_mj.studies import scenarios, speedrange
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError, ParameterError
from cpg_mj.util.io import json_safe

__all__ = ["write_run", "read_run", "ranking_table", "default_run_dir", "config_dict", "config_hash",
           "model_hashes", "versions", "git_commit", "MANIFEST", "TOOL", "check_run_dir", "file_hashes",
           "replace_previous_run"]

CSV_COLUMNS = (
    "rank", "name", "c", "upright", "fell_at", "score", "score_std", *TERMS, "forward_speed_mps",
    "cost_of_transport", "work_j", "mean_power_w", "roll_rms_deg", "pitch_rms_deg", "min_torso_up",
    "lateral_drift_m", "heading_change_deg", "froude", "phase_error_cycles", "gait_period_s",
    "duty_factor", "positive_work_j", "electrical_energy_j", "cot_positive", "cot_electrical",
    "footfall_error_cycles", "hind_duty_factor", "limb_phase", "gait_class",
)


def default_run_dir(cfg) -> Path:
    """``results/<time>-<robot>``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("results") / f"{stamp}-{io.file_name_part(cfg.sim.robot_name)}"


def prepare_run_dir(out_dir, cfg, video: bool = True) -> Path:
    """Create the run folder (default ``results/<time>-<robot>``).

    A previous run there is replaced as a whole: the files its manifest lists are
    removed first, so no stale recording or video survives; any other file stays and is
    never listed in the new manifest. A non-empty folder that is not a previous run is
    refused (:func:`check_run_dir`).
    """
    if out_dir is None:
        out_dir = default_run_dir(cfg)
    old = check_run_dir(out_dir, "evaluate")
    out = io.ensure_dir(out_dir)
    return _replace_and_make(out, old, video)


def _replace_and_make(out: Path, old, video: bool) -> Path:
    replace_previous_run(out, old)
    for sub in ("recordings", "plots") + (("videos",) if video else ()):
        io.ensure_dir(out / sub)
    return out


def planned_files(res, video: bool) -> list[str]:
    """Every file :func:`write_run` may write, relative to the run folder (manifest last)."""
    names = [f"recordings/{name}_seed{seed}.npz" for name, by in res.recordings.items() for seed in by]
    for m in res.modes:
        names += [f"plots/signals_{m.name}.png", f"plots/gait_{m.name}.png"]
    names.append("plots/scores.png")
    if video:
        names += [f"videos/{m.name}.mp4" for m in res.modes] + ["contact_sheet.png"]
    if getattr(res, "scenarios", None):
        names += ["robustness.json", "robustness.md", "plots/scenario_heatmap.png"]
        names += [scenarios.recording_file(sc, k, m, w) for sc, by in res.scenario_recordings.items()
                  for (m, k, w) in by]
        if video:
            names += [f for f, _, _ in failed_videos(res)]
    if getattr(res, "speed", None):
        names += ["speed_range.json", "plots/cot_speed.png"]
    return names + ["scores.json", "scores.csv", "index.html"]


def ranking_table(rows: list[dict]) -> str:
    """The ranking as a Markdown table (also printed by ``cpg-mj evaluate``)."""
    head = ("| rank | mode | score (± spread) | " + " | ".join(TERMS)
            + " | speed m/s | CoT | work J | roll/pitch RMS deg | phase err | upright |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for i, r in enumerate(rows, 1):
        cot = r["cost_of_transport"]
        cot_s = "inf" if not np.isfinite(cot) else f"{cot:.2f}"
        up = "yes" if r["upright"] else (f"FAILED {r['fell_at']:.1f} s" if r.get("failed") else f"FELL {r['fell_at']:.1f} s")
        lines.append(
            f"| {i} | {r['name']} | {r['score']:.3f} ± {r['score_std']:.3f} | "
            + " | ".join(f"{r[k]:.2f}" for k in TERMS)
            + f" | {r['forward_speed_mps']:.3f} | {cot_s} | {r['work_j']:.0f} | "
            f"{r['roll_rms_deg']:.1f}/{r['pitch_rms_deg']:.1f} | {r['phase_error_cycles']:.3f} | {up} |"
        )
    return "\n".join(lines)


def _csv_text(rows: list[dict]) -> str:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for i, r in enumerate(rows, 1):
        vals = []
        for c in CSV_COLUMNS:
            v = i if c == "rank" else r[c]
            if c in ("c",):
                v = " ".join(map(str, v))
            elif c == "duty_factor":
                v = " ".join(f"{x:.4f}" for x in v)
            elif isinstance(v, float):
                v = repr(v) if np.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
            elif v is None:
                v = ""
            vals.append(v)
        w.writerow(vals)
    return buf.getvalue()


def write_run(results, out_dir=None, *, video: bool = True, progress: bool = True,
              jobs: int | None = None) -> Path:
    """Write the run folder of an evaluation, exactly as ``cpg-mj evaluate`` does.

    Args:
        results: what :func:`cpg_mj.evaluate` / :func:`cpg_mj.selection.evaluation.run_evaluation`
            returned.
        out_dir: the folder (default ``results/<time>-<robot>``), checked before anything
            is written.
        video: render a video per mode and the contact sheet (skipped with one line when
            no GL backend works).
        progress: print progress and, at the end, where the time went.
        jobs: video worker processes (default: one per core, see :mod:`cpg_mj.output.videos`);
            they render while the recordings and plots are written. ``jobs=1`` renders
            here, after the plots. The files are the same whatever their number.

    Returns:
        The run folder. Every file is written atomically; ``manifest.json`` last.
    """
    if not hasattr(results, "config") or not hasattr(results, "recordings"):
        raise ParameterError(f"write_run needs the Results of cpg_mj.evaluate, got {type(results).__name__}")
    cfg, res = results.config, results
    out_dir = default_run_dir(cfg) if out_dir is None else Path(out_dir)
    if str(out_dir) == "":
        raise io.OutputError("the run folder name is empty")
    io.check_dir_creatable(out_dir)
    check_run_dir(out_dir, "evaluate")
    out = io.ensure_dir(out_dir)
    with RunLock(out):  # a second run into this folder is refused while this one writes
        _replace_and_make(out, previous_run(out, "evaluate"), video)
        say = (lambda s: print(s, file=sys.stderr)) if progress else (lambda s: None)
        planned = planned_files(res, video)
        # first: a manifest that says "writing" and what will be written, so that a killed
        # run is recognised as ours and replaced as a whole by the next run into this folder
        io.write_json(out / MANIFEST, {"tool": TOOL, "kind": "evaluate", "status": "writing", "planned": planned})
        t_start = time.time()
        run, video_note = _start_videos(out, cfg, res, say, jobs, video)
        # no GL backend: the videos stay planned, and the manifest says they are missing and why
        try:
            _write_files(out, cfg, res, say, run, video_note, video, planned, t_start, progress)
        except BaseException:
            if run is not None:
                run.abort()
            raise
    return out


def _write_files(out, cfg, res, say, run, video_note, video, planned, t_start, progress) -> None:
    t0 = time.time()
    for name, by_seed in res.recordings.items():
        for seed, rec in by_seed.items():
            io.save_recording(out / "recordings" / f"{name}_seed{seed}.npz", rec)
    t_recordings = time.time() - t0
    by = {m.name: m for m in res.modes}
    sel = res.selection
    t0 = time.time()
    for m in res.modes:
        rec = res.recordings[m.name][cfg.seed_list[0]]
        plots.mode_signals_figure(rec, m.name, out / "plots" / f"signals_{m.name}.png")
        t1 = float(rec["t"][-1])
        plots.gait_diagram(footfall(rec, cfg.settle_s), m.name, out / "plots" / f"gait_{m.name}.png",
                           max(cfg.settle_s, t1 - 4.0), t1, m.intended_lags)
    plots.score_chart(res.rows, TERMS, out / "plots" / "scores.png", sel.mode, res.pareto, res.tie)
    t_plots = time.time() - t0

    t0 = time.time()
    video_stats = None
    if run is not None:
        try:
            results = run.finish()
            video_stats = run.stats
            names = {m.name for m in res.modes}
            render.contact_sheet({r.name: r.sheet for r in results if r.name in names}, out / "contact_sheet.png")
        except Exception as e:  # noqa: BLE001 - a failed video never loses the evaluation
            run.abort()
            why = " ".join(str(e).split()) if isinstance(e, CpgMjError) else f"{type(e).__name__}: {' '.join(str(e).split())}"
            video_note = f"video rendering failed ({io.shorten(why, 300)})"
            print(f"cpg-mj: {video_note}; writing the scores, recordings and plots without the videos",
                  file=sys.stderr)
    t_video = time.time() - t0  # the wait for the videos after the plots

    t0 = time.time()
    none = res.selected is None
    summary = {
        "selected": None if none else sel.mode,
        "why": ("no mode stayed upright in every seed, so none is selected; " + sel.why) if none else sel.why,
        "tie": list(res.tie) if res.tie else ([sel.mode] if not none else []),
        "decided": bool(res.decision.decided) if res.decision else None,
        "decision": res.decision.to_dict() if res.decision else None,
        "pareto": list(res.pareto),
        "ranking": [[n, t] for n, t in sel.ranking],
        "weights": cfg.weights.as_dict(),
        "parameters": config_dict(cfg),
        "versions": versions(),
        "speed_definition": SPEED_DEFINITION,
        "modes": res.rows,
        "seeds": cfg.seed_list,
        "video": video_note or ("rendered" if video else "disabled"),
    }
    extra_html = _write_scenarios(out, res, summary, run, video_stats)
    extra_html += _footfall_html(res.rows)
    io.write_json(out / "scores.json", summary)
    io.write_text(out / "scores.csv", _csv_text(res.rows))
    io.write_text(out / "index.html", _html(res, cfg, sel, video_note, by, video, none).replace(
        "<h2>Contact sheet</h2>", extra_html + "<h2>Contact sheet</h2>"))
    timing = _timing(res.timing, t_recordings, t_plots, t_video, time.time() - t0, t_start, video_stats)
    _write_manifest(out, cfg, timing, planned, video_stats, video_note if video else None)
    if progress:
        print(time_line(timing, video_stats), file=sys.stderr)


def _write_scenarios(out: Path, res, summary: dict, run, video_stats) -> str:
    """The scenario suite's and speed range's files (and their entries in ``summary``);
    returns their part of index.html."""
    if not (res.scenarios or res.speed):
        return ""
    if res.scenarios:
        summary["scenarios"] = res.scenarios
        io.write_json(out / "robustness.json", res.scenarios)
        io.write_text(out / "robustness.md", scenarios.robustness_table(res.scenarios) + "\n\n"
                      + scenarios.selection_lines(res.scenarios) + "\n")
        scenarios.heatmap(res.scenarios, out / "plots" / "scenario_heatmap.png")
        if any(res.scenario_recordings.values()):
            (out / "recordings" / "scenarios").mkdir(parents=True, exist_ok=True)
        for sc, by in res.scenario_recordings.items():
            for (m, k, w), rec in by.items():
                io.save_recording(out / scenarios.recording_file(sc, k, m, w), rec)
    if res.speed:
        summary["speed_range"] = res.speed
        io.write_json(out / "speed_range.json", res.speed)
        speedrange.plot(res.speed, out / "plots" / "cot_speed.png")
    kept = {scenarios.recording_file(sc, k, m, w) for sc, by in res.scenario_recordings.items() for (m, k, w) in by}
    if run is not None and video_stats is not None:
        kept |= {f for f, _, _ in failed_videos(res) if (out / f).is_file()}
    return scenarios.html_section(res.scenarios, res.speed, kept) if res.scenarios else ""


def failed_videos(res) -> list[tuple[str, str, object]]:
    """``(file, label, recording)`` of every kept failed scenario run: filmed with videos on."""
    out = []
    for sc, by in (getattr(res, "scenario_recordings", None) or {}).items():
        for (m, k, w), rec in by.items():
            if w == "failed":
                out.append((scenarios.video_file(sc, k, m), f"{m} {sc} {k} failed", rec))
    return out


def _start_videos(out: Path, cfg, res, say, jobs, video):
    """Launch the video workers (or say in one line why there are no videos)."""
    if not video:
        return None, None
    problem = render.gl_problem()
    if problem:
        # not progress but a missing output: said even with --quiet, on one line
        print(f"cpg-mj: {problem}; continuing without videos", file=sys.stderr)
        try:
            (out / "videos").rmdir()  # no empty folder that looks like missing files
        except OSError:
            pass
        return None, problem
    seed = cfg.seed_list[0]
    todo = [videos.VideoJob(cfg.sim.robot, m.name, np.asarray(res.recordings[m.name][seed]["t"]),
                            np.asarray(res.recordings[m.name][seed]["qpos"]), str(out / "videos" / f"{m.name}.mp4"),
                            settle_s=cfg.settle_s) for m in res.modes]
    failed = failed_videos(res)
    if failed:
        (out / "videos" / "scenarios").mkdir(parents=True, exist_ok=True)
    todo += [videos.VideoJob(cfg.sim.robot, label, np.asarray(rec["t"]), np.asarray(rec["qpos"]), str(out / f))
             for f, label, rec in failed]
    run = videos.VideoRun(todo, jobs, say)
    if run.jobs > 1:
        say(f"rendering {len(todo)} videos in {run.jobs} worker processes")
    return run.start(), None


def _timing(wall_s: dict, recordings, plots_s, video_wait, writing, t_start, video_stats) -> dict:
    """``wall_seconds`` of the manifest: every phase, and the total of simulating and writing."""
    video = video_stats["wall_s"] if video_stats else video_wait
    total = sum(wall_s.values()) + (time.time() - t_start)
    return dict(wall_s, plots=plots_s, video=video, video_wait=video_wait, recordings=recordings,
                writing=recordings + writing, total=total)


def time_line(timing: dict, video_stats: dict | None) -> str:
    """The one-line breakdown ``evaluate`` prints at the end."""
    parts = [f"physics {timing['simulate']:.1f} s", f"metrics {timing['metrics']:.1f} s",
             f"plots {timing['plots']:.1f} s"]
    if video_stats:
        busy = video_stats["cores_busy"]
        overlap = "; plots and recordings written meanwhile" if video_stats["jobs"] > 1 else ""
        parts.append(f"video {timing['video']:.1f} s ({video_stats['videos']} videos, {video_stats['frames']} frames, "
                     f"{video_stats['jobs']} job{'s' if video_stats['jobs'] > 1 else ''}, "
                     f"{'?' if busy is None else f'{100 * busy:.0f}%'} of {video_stats['cores']} cores busy{overlap})")
    else:
        parts.append("video 0.0 s")
    parts.append(f"writing {timing['writing']:.1f} s")
    return f"time: {', '.join(parts)}; total {timing['total']:.1f} s"


COMPLETE = ("complete", "complete_without_videos")
"""Statuses of a run whose scores, recordings and plots are all written: ``complete``, or
``complete_without_videos`` when videos were asked for but some are missing (no GL
backend, or rendering failed); the manifest's ``missing`` says which files and why."""


def _write_manifest(out: Path, cfg, timing: dict, planned=None, video_stats: dict | None = None,
                    video_problem: str | None = None) -> None:
    files = file_hashes(out, planned)
    missing = {n: (video_problem if n.startswith("videos/") or n == "contact_sheet.png" else None)
               for n in (planned or []) if n != MANIFEST and n not in files}
    if not missing:
        status = "complete"
    elif all(why is not None for why in missing.values()):
        status = "complete_without_videos"
    else:
        status = "incomplete"
    io.write_json(out / MANIFEST, json_safe({
        "tool": TOOL,
        "kind": "evaluate",
        "status": status,
        "missing": {n: why or "not written" for n, why in missing.items()},
        "created": datetime.datetime.now().isoformat(timespec="seconds"),
        "command": sys.argv,
        "config": config_dict(cfg),
        "config_hash": config_hash(cfg),
        "seeds": cfg.seed_list,
        "versions": versions(),
        "git_commit": git_commit(),
        "model_files": model_hashes(cfg.sim.robot),
        "files": files,
        "wall_seconds": timing,
        "video_work": video_stats,
    }))


def read_run(path) -> dict:
    """Read a run folder's ``scores.json``; refuse a folder that did not complete.

    A run whose status is one of :data:`COMPLETE` is read: ``complete_without_videos``
    has every score, recording and plot (only videos are missing, listed in the
    manifest's ``missing``)."""
    p = Path(path)
    man = p / MANIFEST
    if not man.is_file():
        raise CpgMjError(f"{p}: no {MANIFEST}: the run did not complete")
    try:
        m = io.read_json(man, f"{p}: {MANIFEST}")
    except CpgMjError as e:
        raise CpgMjError(f"{p}: unreadable {MANIFEST} ({io.shorten(e, 200)})") from None
    if not isinstance(m, dict) or m.get("status") not in COMPLETE:
        status = m.get("status") if isinstance(m, dict) else None
        raise CpgMjError(f"{p}: run status is {io.excerpt(status)}, not complete: the run did not complete")
    scores = p / "scores.json"
    try:
        data = io.read_input_bytes(scores, f"{p}: scores.json", CpgMjError, io.MAX_JSON_BYTES)
    except CpgMjError as e:
        raise CpgMjError(f"{p}: the manifest says complete but scores.json is unreadable ({e})") from None
    files = m.get("files")
    want = files.get("scores.json") if isinstance(files, dict) else None
    if want is not None and hashlib.sha256(data).hexdigest() != want:
        raise CpgMjError(f"{p}: scores.json does not match the manifest (changed since the run completed)")
    if isinstance(files, dict):  # every recording, plot and video the manifest vouches for
        missing = [n for n in files if isinstance(n, str) and not (p / n).is_file()]
        if missing:
            raise CpgMjError(f"{p}: {len(missing)} file(s) the manifest lists are missing, e.g. "
                             f"{io.excerpt(missing[0])}: the run folder is incomplete")
    try:
        return io.read_json(scores, f"{p}: scores.json")
    except CpgMjError as e:
        raise CpgMjError(f"{p}: scores.json is not valid JSON ({io.shorten(e, 200)})") from None


def _footfall_html(rows) -> str:
    """The footfall classification table of index.html."""
    e = html.escape
    body = "".join(
        f"<tr><td>{e(r['name'])}</td><td>{' '.join(f'{x:.2f}' for x in r['touchdown_lags'])}</td>"
        f"<td>{r['footfall_error_cycles']:.3f}</td><td>{' '.join(f'{x:.1f}' for x in r['touchdowns_per_cycle'])}</td>"
        f"<td>{' '.join(f'{x:.2f}' for x in r['duty_factor'])}</td>"
        f"<td>{r['hind_duty_factor']:.2f}</td><td>{r['limb_phase']:.2f}</td><td>{e(str(r['gait_class']))}</td></tr>"
        for r in rows)
    return ("<h2>Footfalls (Hildebrand)</h2><table><tr><th>mode</th><th>touchdown lags behind LF (LF RF LH RH)</th>"
            "<th>footfall error (cycles)</th><th>touchdowns per cycle</th><th>duty factor</th><th>hind duty</th><th>limb phase</th><th>class</th></tr>"
            f"{body}</table>")


def tie_text(selected: str, tie) -> str:
    """``", tied with ... (cannot be told apart at 95%)"`` when ``tie`` holds more than one
    mode, else ``""``: how the CLI and index.html say a tie."""
    if len(tie) < 2:
        return ""
    return f", tied with {', '.join(m for m in tie if m != selected)} (cannot be told apart at 95%)"


def _html(res, cfg, sel, video_note, by, video, none=False) -> str:
    e = html.escape
    rows = []
    for i, r in enumerate(res.rows, 1):
        cot = r["cost_of_transport"]
        cls = ' class="sel"' if r["name"] == sel.mode and not none else ""
        rows.append(
            f"<tr{cls}><td>{i}</td><td>{e(r['name'])}</td><td>{r['score']:.3f} ± {r['score_std']:.3f}</td>"
            + "".join(f"<td>{r[k]:.2f}</td>" for k in TERMS)
            + f"<td>{r['forward_speed_mps']:.3f}</td><td>{'inf' if not np.isfinite(cot) else f'{cot:.2f}'}</td>"
            f"<td>{r['work_j']:.0f}</td><td>{r['roll_rms_deg']:.1f} / {r['pitch_rms_deg']:.1f}</td>"
            f"<td>{r['phase_error_cycles']:.3f}</td><td>{'yes' if r['upright'] else ('FAILED' if r.get('failed') else 'FELL') + ' at %.1f s' % r['fell_at']}</td>"
            f"<td>{'&#9733;' if r['name'] in res.pareto else ''}</td></tr>"
        )
    modes_html = []
    for m in res.modes:
        vid = (f'<video src="videos/{m.name}.mp4" controls muted loop width="480"></video>'
               if video and not video_note else "")
        modes_html.append(
            f'<div class="mode"><h3>{e(m.name)} <small>{e(str(list(m.flat)))}</small></h3>{vid}'
            f'<img src="plots/gait_{m.name}.png" width="640"><img src="plots/signals_{m.name}.png" width="640"></div>'
        )
    sheet = '<img src="contact_sheet.png" style="max-width:100%">' if video and not video_note else \
        f"<p><b>No videos:</b> {e(video_note or 'disabled (--no-video)')}</p>"
    terms = ", ".join(f"{k} {v:g}" for k, v in cfg.weights.as_dict().items())
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>cpg-mj evaluation: {e(cfg.sim.robot_name)}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1400px}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}} tr.sel{{background:#ffe9a8}}
.mode{{display:inline-block;vertical-align:top;margin:1em 1em 2em 0}} img,video{{display:block;margin:4px 0}}</style>
</head><body>
<h1>cpg-mj evaluation: {e(cfg.sim.robot_name)}, {cfg.sim.seconds:g} s, {cfg.seeds} seeds, {cfg.sim.frequency_hz:g} Hz</h1>
<p><b>Selected: {e('none: no mode stayed upright in every seed' if none else
    sel.mode + tie_text(sel.mode, res.tie))}</b>. {e(sel.why)}</p>
<p>Pareto front (forward speed up, cost of transport down, stability up): {e(', '.join(res.pareto) or '(none)')}.
Weights: {e(terms)}.</p>
<table><tr><th>rank</th><th>mode</th><th>score</th>{''.join(f'<th>{k}</th>' for k in TERMS)}
<th>speed m/s</th><th>CoT</th><th>work J</th><th>roll/pitch RMS deg</th><th>phase err (cycles)</th><th>upright</th><th>Pareto</th></tr>
{''.join(rows)}</table>
<img src="plots/scores.png" width="900">
<h2>Contact sheet</h2>{sheet}
<h2>Modes</h2>{''.join(modes_html)}
<p>Files: <a href="scores.json">scores.json</a>, <a href="scores.csv">scores.csv</a>, <a href="manifest.json">manifest.json</a>, recordings/*.npz.</p>
</body></html>
"""
