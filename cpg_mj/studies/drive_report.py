"""What a drive writes: ``drive.json``, ``controllers.csv``, ``course.png``, ``selector.mp4``,
the recordings and the selector's decisions (:mod:`cpg_mj.studies.drive` runs it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cpg_mj.metrics.physics import SPEED_DEFINITION
from cpg_mj.metrics.physics import moving_speed as physics_moving_speed
from cpg_mj.output import render
from cpg_mj.output.plots import plt
from cpg_mj.output.provenance import config_dict, git_commit, versions
from cpg_mj.output.runfolder import run_folder
from cpg_mj.studies.drive import aggregate_metrics, summary
from cpg_mj.util import io

OFF_LINE_MIN_M = 0.25
"""The course plot's off-line panel spans at least +- this (m), and at most 1.25 times the
largest offset of the selector and the best fixed mode: a baseline that wanders further
runs off the panel, its largest offset in its label."""

METRIC_COLUMNS = ("controller", "seeds", "falls", "completed", "switches", "energy_per_m_j", "energy_per_m_ci95",
                  "minus_selector_j_per_m", "verdict", "tracking_rms_mps", "unreached_s", "off_speed_s",
                  "off_line_rms_m", "off_line_max_m", "modes_used")


def _file(name: str, seed: int) -> str:
    return f"recordings/{name.replace(' ', '_').replace('/', '-')}_seed{seed}.npz"


def _index(res: dict, name: str, seed: int = 0) -> int:
    return res["jobs"].index((name, seed))


def course_plot(res: dict, path: Path, title: str) -> Path:
    """Ground profile with the selector's modes as bands; speeds and command; gait frequency;
    the torso's distance from the course's centre line (what the heading loop corrects):
    all against the distance along the course."""
    course, ground, log, names = res["course"], res["ground"], res["log"], res["names"]
    i = _index(res, "selector")
    rec = res["recordings"][i]
    x = np.asarray(rec.torso_pos)[:, 0] - ground.x0
    dt = float(rec.t[1] - rec.t[0])
    fig, (gx, ax, fx, yx) = plt.subplots(4, 1, figsize=(11, 9.5), sharex=True, height_ratios=(1.6, 2.4, 1.2, 1.2),
                                         constrained_layout=True)
    xs = np.linspace(-0.5, course.length_m + 0.5, 600)
    zs = ground.height(xs + ground.x0)
    gx.fill_between(xs, zs - 0.3, zs, color="0.55")
    gx.set_ylim(float(zs.min()) - 0.1, float(zs.max()) + 0.45)
    for j, seg in enumerate(course.segments):
        a = float(course.starts_m[j])
        gx.axvline(a, color="k", lw=0.5, alpha=0.4)
        gx.text(a + 0.5 * seg.length, float(ground.height(ground.x0 + a + 0.5 * seg.length)) + 0.05,
                f"{seg.speed_mps:g} m/s\n{seg.ground_text()}", ha="center", va="bottom", fontsize=8)
    colors = plt.get_cmap("tab10")
    xd = np.interp(log.t[i], rec.t, x)
    used = list(dict.fromkeys(names[m] for m in log.mode[i]))
    k0 = 0
    for k in range(1, len(xd) + 1):
        if k == len(xd) or log.mode[i, k] != log.mode[i, k0]:
            c = colors(used.index(names[log.mode[i, k0]]) % 10)
            for a in (gx, ax, fx, yx):
                a.axvspan(xd[k0], xd[k - 1], color=c, alpha=0.18, lw=0)
            k0 = k
    for m in used:
        gx.plot([], [], color=colors(used.index(m) % 10), lw=6, alpha=0.4, label=f"selector: {m}")
    gx.legend(loc="upper left", fontsize=8, ncol=4)
    gx.set_ylabel("ground, m")
    gx.set_title(title)
    ax.step(xd, log.command[i], where="post", color="k", lw=1.5, label="command")
    ax.plot(x, physics_moving_speed(rec.torso_pos, rec.torso_quat, dt, 1.0), color="tab:blue", lw=1.6,
            label="selector")
    agg = aggregate_metrics(res["metrics"])
    done = [r for r in agg if r["controller"].startswith("fixed ") and r.get("verdict") != "did not complete"]
    others = ([min(done, key=lambda r: r["energy_per_m_j"])["controller"]] if done else []) + \
        ["threshold walk/trot/gallop"]
    recs = {name: res["recordings"][_index(res, name)] for name in others}
    y_sel = np.asarray(rec.torso_pos)[:, 1] - ground.y0
    ys = {name: np.asarray(r.torso_pos)[:, 1] - ground.y0 for name, r in recs.items()}
    scale = [y_sel] + [y for name, y in ys.items() if name.startswith("fixed ")]
    lim = max(OFF_LINE_MIN_M, 1.25 * float(np.nanmax(np.abs(np.concatenate(scale)))))
    yx.plot(x, y_sel, color="tab:blue", lw=1.6, label="selector")
    for name, col in zip(others, ("tab:green", "tab:red")):
        pos, y = np.asarray(recs[name].torso_pos), ys[name]
        ax.plot(pos[:, 0] - ground.x0, physics_moving_speed(recs[name].torso_pos, recs[name].torso_quat, dt, 1.0),
                color=col, lw=1, alpha=0.75, label=name)
        far = float(np.nanmax(np.abs(y)))
        yx.plot(pos[:, 0] - ground.x0, y, color=col, lw=1, alpha=0.75,
                label=name if far <= lim else f"{name} (off the panel: up to {far:.2f} m)")
    yx.set_ylim(-lim, lim)
    ax.set_ylabel("speed (1 s), m/s")
    ax.legend(loc="upper left", fontsize=8)
    fx.plot(xd, log.frequency[i], color="tab:blue")
    fx.set_ylabel("gait freq., Hz")
    yx.axhline(0.0, color="k", lw=0.5, alpha=0.4)
    yx.set_ylabel("off centre line, m")
    yx.legend(loc="upper left", fontsize=8)
    yx.set_xlabel("distance along the course, m")
    yx.set_xlim(-0.5, course.length_m + 0.5)
    with io.atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def drive_video(res: dict, path: Path) -> str | None:
    """The selector's run (seed 0): mode, command, speed and ground on screen. Returns None,
    or the one-line reason there is no video (no working OpenGL backend)."""
    problem = render.gl_problem()
    if problem is not None:
        return problem
    course, ground, log, names = res["course"], res["ground"], res["log"], res["names"]
    i = _index(res, "selector")
    rec = res["recordings"][i]
    t = np.asarray(rec.t)
    dt = float(t[1] - t[0])
    v = physics_moving_speed(rec.torso_pos, rec.torso_quat, dt, 1.0)
    x = np.asarray(rec.torso_pos)[:, 0] - ground.x0
    d_of = np.clip(np.searchsorted(log.t[i], t, side="right") - 1, 0, log.t.shape[1] - 1)
    cam = render.Camera(res["model"], res["sim"].robot.camera)

    def label(k):
        d = d_of[k]
        seg = course.segments[int(course.ground_at(x[k]))]
        speed = "  -  " if not np.isfinite(v[k]) else f"{v[k]:.2f}"
        return (f"{names[log.mode[i, d]]}  cmd {log.command[i, d]:.2f}  speed {speed} m/s  "
                f"ground: {seg.ground_text()}  t {t[k]:5.1f} s")
    try:
        render.write_video(cam, rec, path, "", label_at=label)
    finally:
        cam.close()
    return None


def drive_files(res: dict, out_dir, settings: dict, video: bool = True, say=print) -> list[str]:
    """The files :func:`write_drive` writes (relative paths; the video only when GL works)."""
    return [_file(n, s) for n, s in res["jobs"]] + ["decisions.npz", "course.png", "course.json",
                                                     "controllers.csv", "drive.json"] + \
        (["selector.mp4"] if video and not render.gl_problem() else [])


@run_folder("drive", lambda *a, **k: drive_files(*a, **k))
def write_drive(res: dict, out_dir, settings: dict, video: bool = True, say=print) -> Path:
    """The run folder (see :func:`drive_files`); ``drive.json`` is written last."""
    out = io.ensure_dir(out_dir)
    io.ensure_dir(out / "recordings")
    for (name, seed), rec in zip(res["jobs"], res["recordings"]):
        io.save_recording(out / _file(name, seed), rec)
    log = res["log"]
    io.save_npz(out / "decisions.npz", t=log.t, mode=log.mode, frequency=log.frequency, command=log.command,
                segment=log.segment, speed=log.speed, modes=np.array(res["names"]),
                controllers=np.array([n for n, _ in res["jobs"]]), seeds=np.array([s for _, s in res["jobs"]]))
    agg = aggregate_metrics(res["metrics"])
    sim = res["sim"]
    course_plot(res, out / "course.png", f"{sim.robot_name}: {res['course'].name}")
    io.write_json(out / "course.json", res["course"].as_dict())
    if video:
        why = drive_video(res, out / "selector.mp4")
        if why:
            say(f"no video: {why}")
    io.write_text(out / "controllers.csv", io.csv_text(METRIC_COLUMNS, agg))
    i = _index(res, "selector")
    names = res["names"]
    switches = [{"t": float(log.t[i, d - 1]), "from": names[log.mode[i, d - 1]], "to": names[log.mode[i, d]]}
                for d in range(1, log.t.shape[1]) if log.mode[i, d] != log.mode[i, d - 1]]
    io.write_json(out / "drive.json", {
        "robot": sim.robot_name, "course": res["course"].as_dict(), "settings": settings, "sim": config_dict(sim),
        "summary": summary(agg), "controllers": agg, "runs": res["metrics"], "selector_switches": switches,
        "data_provenance": res["data"].provenance, "speed_definition": SPEED_DEFINITION,
        "versions": versions(), "git_commit": git_commit(), "status": "complete",
    })
    return out


def controllers_text(agg: list[dict]) -> str:
    lines = [f"{'controller':28s} {'falls':>5s} {'done':>4s} {'switch':>6s} {'J/m':>7s} {'- selector J/m':>16s} "
             f"{'RMS m/s':>8s} {'unreached s':>11s}  verdict"]
    for r in agg:
        d = r.get("minus_selector_j_per_m")
        dd = "" if d is None else f"{d[0]:+7.1f} +- {d[1]:5.1f}"
        lines.append(f"{r['controller']:28s} {r['falls']:5d} {r['completed']:4d} {r['switches']:6.1f} "
                     f"{r['energy_per_m_j']:7.1f} {dd:>16s} {r['tracking_rms_mps']:8.3f} {r['unreached_s']:11.1f}  "
                     f"{r.get('verdict', '')}")
    return "\n".join(lines)


MANY_SEEDS = 1000
"""Above this many seeds a tie is not a matter of running more: said as "more than"."""


def separate_text(s: dict) -> str:
    """`` (about N seeds would separate them at this spread)`` after a tie with the best
    fixed mode, when the summary says how many; else empty."""
    n = s.get("best_fixed_seeds_to_separate")
    if s.get("versus_best_fixed") != "tie" or not isinstance(n, (int, float)) or not math.isfinite(n):
        return ""
    if n > MANY_SEEDS:
        return f" (more than {MANY_SEEDS} seeds would be needed to separate them at this spread)"
    return f" (about {n:.0f} seeds would separate them at this spread)"


def oracle_text(o: dict | None) -> str:
    """One sentence: what taking the cheapest fixed mode on each segment, switching for free,
    costs against the best fixed mode (:func:`~cpg_mj.studies.drive.oracle`). Not a bound
    on the selector, whose gait changes within a segment as no fixed mode's does."""
    if o is None:
        return "No fixed mode completed every segment in every seed."
    gain = 1.0 - o["energy_per_m_j"] / o["best_fixed_energy_per_m_j"]
    picks = ", ".join(c.removeprefix("fixed ") for c in o["per_segment"])
    return (f"Taking the cheapest fixed mode on each segment ({picks}), switching for free, costs "
            f"{o['energy_per_m_j']:.1f} J/m against {o['best_fixed']}'s {o['best_fixed_energy_per_m_j']:.1f} over the "
            f"same segments ({100 * gain:.1f}% less).")


def selector_text(res: dict) -> str:
    """One line: the selector's first mode and its switches (seed 0)."""
    log, names = res["log"], res["names"]
    i = _index(res, "selector")
    sw = [(log.t[i, d - 1], names[log.mode[i, d]]) for d in range(1, log.t.shape[1])
          if log.mode[i, d] != log.mode[i, d - 1]]
    return (f"selector (seed 0): starts in {names[log.mode[i, 0]]}, switches " +
            (", ".join(f"to {m} at {t:.1f} s" for t, m in sw) or "never"))
