"""The studies users wait for, timed as a user runs them: a fresh process each, at its
defaults (``cpg-mj bench --commands``), and ``evaluate``'s video jobs side by side
(``--compare-jobs``). Numbers are printed; nothing is asserted."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def median(xs) -> float:
    """The median of ``xs`` as a float."""
    return float(np.median(np.asarray(xs, dtype=float)))


def spread(xs) -> dict:
    """Min, quartiles and max of ``xs`` (the spread reported beside each median)."""
    a = np.asarray(xs, dtype=float)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"min": float(a.min()), "q1": float(q1), "median": float(med), "q3": float(q3), "max": float(a.max())}


def _cpu_children() -> float:
    t = os.times()
    return t.children_user + t.children_system


def timed_command(argv: list[str], folder: Path) -> dict:
    """Run ``cpg-mj ARGV`` in a fresh process (as a user would); wall and CPU time, and its manifest.

    The command writes ``folder/manifest.json``; when its ``wall_seconds`` has a
    ``simulate`` entry (the physics), the physics share is that over the wall time.
    """
    c0, t0 = _cpu_children(), time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "cpg_mj", *argv], capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if res.returncode != 0:
        tail = " ".join(res.stderr.strip().splitlines()[-1:]) or f"exit status {res.returncode}"
        raise RuntimeError(f"cpg-mj {' '.join(argv)} failed: {tail}")
    man = json.loads((folder / "manifest.json").read_text())
    ws = man.get("wall_seconds") or {}
    physics = ws.get("simulate")
    return {"argv": list(argv), "shown_argv": shown_argv(argv), "wall_s": wall, "cores_busy": cpu / (wall * (os.cpu_count() or 1)),
            "physics_s": physics, "physics_share": physics / wall if physics is not None else None,
            "wall_seconds": ws, "video_work": man.get("video_work"), "files": man.get("files", {})}


def command_evaluate(robot: str, seconds: float, folder: Path, jobs: int | None = None) -> dict:
    """``cpg-mj evaluate`` (3 seeds, videos) into ``folder``: see :func:`timed_command`."""
    argv = ["evaluate", "--robot", robot, "--seconds", f"{seconds:g}", "--quiet", "--out", str(folder)]
    if jobs is not None:
        argv += ["--jobs", str(jobs)]
    return timed_command(argv, folder)


def _at_defaults(*argv: str):
    """A command timed at its defaults (``seconds`` is evaluate's only)."""
    def run(robot: str, seconds: float, folder: Path) -> dict:
        return timed_command([argv[0], "--robot", robot, *argv[1:], "--quiet", "--out", str(folder)], folder)
    return run


COMMANDS = {
    "evaluate": command_evaluate,
    "suite": _at_defaults("evaluate", "--scenario", "all", "--no-video"),
    "transitions": _at_defaults("transitions"),
    "tune": _at_defaults("tune"),
    "drive": _at_defaults("drive", "--course", "climb"),
}
"""The studies users wait for, each timed as a fresh process at its defaults, a line each:
name -> fn(robot, seconds, folder): ``evaluate`` (``--evaluate-seconds``, videos), the
scenario suite (``evaluate --scenario all --no-video``), ``transitions``, ``tune``, and
``drive`` on the climbing course (with its video)."""

STUDY_COMMANDS = ("evaluate", "suite", "transitions", "tune", "drive")
"""``--commands all``: every study of the time-to-answer table."""


def command_line(name: str, r: dict) -> str:
    ws = r["wall_seconds"] or {}
    parts = ", ".join(f"{k} {ws[k]:.1f} s" for k in ("metrics", "plots", "video", "writing") if k in ws)
    vw = r.get("video_work") or {}
    jobs = f", {vw['jobs']} video jobs ({100 * vw['cores_busy']:.0f}% of cores busy making videos)" if vw else ""
    physics = (f", physics {r['physics_s']:.1f} s = {100 * r['physics_share']:.0f}% of it"
               if r.get("physics_s") is not None else "")
    detail = f" ({parts}{jobs})" if parts or jobs else ""
    return (f"{name}: {r['wall_s']:.1f} s wall ({r['wall_s'] / 60:.1f} min), {100 * r['cores_busy']:.0f}% of the "
            f"cores busy{physics}{detail}: cpg-mj {' '.join(r['shown_argv'])}")


def shown_argv(argv) -> list[str]:
    """A timed command's arguments as a user would type them (no ``--quiet``, no ``--out``)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--out":
            skip = True
        elif a != "--quiet":
            out.append(a)
    return out


def compare_jobs(robot: str, seconds: float, pairs: int, say=print) -> dict:
    """``evaluate`` with ``--jobs 1`` against the default jobs, ``pairs`` times side by side.

    The order alternates every pair. Also checks that both wrote the same videos and
    contact sheet (the manifests' SHA-256).
    """
    one, many, ratios, same = [], [], [], True
    busy, cpu = [], {"jobs_1": [], "default": []}
    with tempfile.TemporaryDirectory() as d:
        for i in range(pairs):
            runs = {}
            for jobs in ((1, None) if i % 2 == 0 else (None, 1)):
                folder = Path(d) / f"run{i}_{jobs or 'default'}"
                runs[jobs] = command_evaluate(robot, seconds, folder, jobs)
            a, b = runs[1], runs[None]
            one.append(a["wall_s"])
            many.append(b["wall_s"])
            ratios.append(b["wall_s"] / a["wall_s"])
            if b.get("video_work"):
                busy.append(b["video_work"]["cores_busy"])
            for key, r in (("jobs_1", a), ("default", b)):
                cpu[key].append((r.get("video_work") or {}).get("cpu_s"))
            va = {k: v for k, v in a["files"].items() if k.startswith("videos/") or k == "contact_sheet.png"}
            vb = {k: v for k, v in b["files"].items() if k.startswith("videos/") or k == "contact_sheet.png"}
            same = same and bool(va) and va == vb
            say(f"  pair {i + 1}: --jobs 1 {a['wall_s']:.1f} s, default ({(b.get('video_work') or {}).get('jobs')} "
                f"jobs) {b['wall_s']:.1f} s, ratio {ratios[-1]:.2f}")
    return {"pairs": pairs, "jobs_1_wall_s": spread(one), "default_wall_s": spread(many),
            "ratio": median(ratios), "ratio_spread": spread(ratios), "per_pair_ratio": ratios,
            "video_cores_busy": spread(busy) if busy else None, "video_cpu_s": cpu, "same_videos": same}
