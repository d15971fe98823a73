"""Automatic selection on a course: the selector and its baselines, closed loop, in one batch.

The paper's title promises an *automatic selection* of locomotion signals, "based on some
evaluation criteria, e.g. energy consumption". ``cpg-mj drive`` runs it on a course
(:mod:`cpg_mj.studies.course`: segments of commanded speed and real ground, built into the
model by :mod:`cpg_mj.studies.terrain`):

* **Controllers** (:mod:`cpg_mj.studies.controllers`): the energy-per-metre selector, each
  fixed mode, and a speed-threshold switcher, every one with its modes' tuned gaits and the
  same PI speed loop, all on the same seeds, kicks and ground, in one batch.
* **Closed loop**: the batch advances :data:`~cpg_mj.studies.controllers.DECISION_S` at a
  time (:meth:`cpg_mj.sim.simulation.Simulation.steer` between), and each controller reads
  its robot's measured speed and place.
* **Switches** of every controller blend the old mode's matrix into the new one's over
  :attr:`~cpg_mj.studies.drive_config.DriveConfig.blend_cycles` gait cycles (0: the
  paper's instant switch); the drive data must have measured its switches with that blend.
* **Measures** (over ``settle_s`` to the course's end): falls, whether the course was
  completed by the time limit, energy per metre (actuator work over the distance travelled,
  :data:`~cpg_mj.metrics.physics.SPEED_DEFINITION`), tracking RMS (1 s centred
  moving-average speed minus the command), ``unreached_s`` (time the mode in use does not
  reach the command by its measured curve), ``off_speed_s`` (time the one-cycle speed is
  more than 20% and 0.05 m/s off the command) and switches; per baseline, the paired
  95% interval of its energy per metre minus the selector's over the seeds both completed.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from cpg_mj.metrics.confidence import difference, t_interval
from cpg_mj.metrics.physics import along_heading, detect_fall, headings, path_length
from cpg_mj.metrics.physics import moving_speed as physics_moving_speed
from cpg_mj.network.schedule import Schedule
from cpg_mj.output.provenance import config_dict
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import Simulation
from cpg_mj.studies import drive_inputs
from cpg_mj.studies.controllers import (
    DECISION_S,
    F_MIN_HZ,
    Fixed,
    Selector,
    SpeedLoop,
    Threshold,
    heading_turn,
    one_cycle_speed,
    situation,
)
from cpg_mj.studies.course import Course, CourseError, command_course, course_path, read_course
from cpg_mj.studies.drive_config import (  # noqa: F401 - the drive's configuration, re-exported
    DEFAULT_COMMAND,
    DRIVE_BOUNDS,
    DRIVE_KEYS,
    MAX_SAMPLES,
    MAX_SPEED_MPS,
    Command,
    DriveConfig,
    DriveError,
    check_size,
    drive_config,
    parse_command,
)
from cpg_mj.studies.drive_data import DriveData, DriveDataError, check_course, read_drive_data, shipped_path
from cpg_mj.studies.terrain import CourseGround, course_model, floor_friction

SETTLE_S = 2.0
FREQUENCY_CEILING_HZ = 5.0
"""The speed loop's highest gait frequency (the tuning's upper bound): it fixes the RK4
steps per control step for every controller alike."""


# ------------------------------------------------------------------------------ inputs
def drive_course(dc: DriveConfig) -> Course:
    if dc.course is None:
        cmd = dc.cmd
        return command_course(cmd.times, cmd.speeds, dc.command_seconds)
    return read_course(course_path(dc.course))


def drive_data(dc: DriveConfig) -> DriveData:
    """The drive data of ``dc``: its file, else the robot's shipped one; the switches of
    :attr:`DriveConfig.transitions` replace the data's when given (its instant style for an
    instant drive, else its smoothed style, whose blend must be the drive's)."""
    name = dc.sim.robot_name
    path = Path(dc.data) if dc.data is not None else shipped_path(name)
    if dc.data is None and not path.is_file():
        raise DriveError(
            f"no drive data for robot {name}: make it with `python experiments/drive_data.py --robot {name} ...` "
            "from its tune, evaluate --gaits, transitions and evaluate --scenario all runs (docs/drive.md), "
            "then pass --data FILE")
    data = read_drive_data(path)
    if data.robot and data.robot != name:
        raise DriveError(f"drive data {path} is for robot {data.robot}, not {name}")
    if dc.transitions is not None:
        if dc.blend_cycles == 0:
            safe = drive_inputs.safe_pairs(dc.transitions, "instant", DriveError)
        else:
            safe = drive_inputs.safe_pairs(dc.transitions, "blend", DriveError, blend_cycles=dc.blend_cycles)
        pairs = {(a, b) for a in data.modes for b in data.modes if a != b}
        sw = {p: {"safe": p in safe, "excess_j": data.switches.get(p, {}).get("excess_j", 0.0)} for p in pairs}
        data = dataclasses.replace(data, switches=sw)
    return data


def prepare(dc: DriveConfig) -> tuple[Course, DriveData, list]:
    """Course, data and controllers, every check made before any simulation."""
    try:
        course = drive_course(dc)
        data = drive_data(dc)
    except (CourseError, DriveDataError) as e:
        raise DriveError(str(e)) from None
    names = [m.name for m in dc.modes]
    missing = [m for m in names if m not in data.curves]
    if missing:
        raise DriveError(f"drive data {data.robot} has no curve for mode {missing[0]!r}")
    for need in ("walk", "trot", "gallop"):
        if need not in names:
            raise DriveError(f"the threshold baseline needs mode {need!r} in the modes")
    if dc.ground_build not in (None, data.ground_build):
        raise DriveError(f"drive data {data.robot} was measured on the {data.ground_build} ground, not the "
                         f"{dc.ground_build} one: make data on it (docs/drive.md) or set --ground-build "
                         f"{data.ground_build}")
    if data.switches and dc.transitions is None and data.switch_blend_cycles != dc.blend_cycles:
        raise DriveError(f"drive data {data.robot} measured its switches blended over {data.switch_blend_cycles:g} "
                         f"gait cycles, the drive blends over {dc.blend_cycles:g}: set --blend "
                         f"{data.switch_blend_cycles:g} or make data with this blend (docs/drive.md)")
    mu = floor_friction(dc.sim.robot.load_model(), dc.sim.robot if ground_build(dc, data) == "seamless" else None)
    try:
        check_course(data, course, names, mu)
    except DriveDataError as e:
        raise DriveError(str(e)) from None
    ctrls = [Selector(data, course, names, dc.dwell_s, floor_mu=mu)] + [Fixed(m) for m in names]
    ctrls.append(Threshold(*dc.thresholds))
    steps = int(math.ceil(course.time_limit_s() / dc.sim.control_dt))
    check_size(len(ctrls) * dc.seeds, steps)
    return course, data, ctrls


# ------------------------------------------------------------------------------ the run
@dataclasses.dataclass
class Log:
    """Every decision of every simulation: arrays (simulations, decisions)."""

    t: np.ndarray
    mode: np.ndarray  # index into the data's modes
    frequency: np.ndarray
    command: np.ndarray
    segment: np.ndarray
    speed: np.ndarray  # one-cycle measured speed (NaN before a cycle)

    @classmethod
    def empty(cls, n: int, nd: int) -> "Log":
        return cls(t=np.full((n, nd), np.nan), mode=np.zeros((n, nd), dtype=np.int64),
                   frequency=np.full((n, nd), np.nan), command=np.full((n, nd), np.nan),
                   segment=np.zeros((n, nd), dtype=np.int64), speed=np.full((n, nd), np.nan))

    @classmethod
    def concatenate(cls, logs: list["Log"]) -> "Log":
        """The rows of ``logs`` one after another (simulations in that order)."""
        return cls(**{f.name: np.concatenate([getattr(g, f.name) for g in logs])
                      for f in dataclasses.fields(cls)})


@dataclasses.dataclass(frozen=True)
class CourseRun:
    """What every batch of a drive shares: the course's model and ground, the run's
    SimConfig, the control steps per decision and in all (none depends on which
    controllers or seeds a batch holds)."""

    model: mujoco.MjModel
    ground: CourseGround
    sim: SimConfig
    every: int
    steps: int


def ground_build(dc: DriveConfig, data: DriveData) -> str:
    """The ground a drive builds (:data:`~cpg_mj.studies.terrain.GROUNDS`): the
    configuration's when it names one, else the one its drive data was measured on."""
    return data.ground_build if dc.ground_build is None else dc.ground_build


def course_run(dc: DriveConfig, course: Course, build: str) -> CourseRun:
    """The :class:`CourseRun` of ``dc`` on ``course``, its ground built as ``build`` (the
    same in every process)."""
    model, ground = course_model(dc.sim.robot, course, build)
    dt = dc.sim.control_dt
    every = max(1, int(round(DECISION_S / dt)))
    steps = int(math.ceil(course.time_limit_s() / dt / every)) * every
    sim = dataclasses.replace(dc.sim, seconds=steps * dt, switch_blend_cycles=dc.blend_cycles)
    return CourseRun(model, ground, sim, every, steps)


def _start(course: Course, data: DriveData, ctrl):
    s0 = situation(course, 0.0, 0.0)
    m0 = ctrl.first(s0)
    mapping, f = data.curves[m0].gait_at(s0.speed)
    return m0, mapping, min(max(f, F_MIN_HZ), FREQUENCY_CEILING_HZ)


def _simulation(dc: DriveConfig, course: Course, data: DriveData, jobs: list, cr: CourseRun,
                nthread: int) -> tuple[Simulation, list]:
    """The batch of ``jobs`` (controller, seed), each in its first mode and gait; the RK4
    steps per control step are fixed by :data:`FREQUENCY_CEILING_HZ`, not by the batch."""
    dt = dc.sim.control_dt
    modes = {m.name: m for m in dc.modes}
    starts = [_start(course, data, c) for c, _ in jobs]
    kicks = [(int(round(t / dt)), dv) for t, dv in course.kicks() if 0 < round(t / dt) < cr.steps]
    S = Simulation(cr.sim, [Schedule.constant(modes[m0]) for m0, _, _ in starts], [s for _, s in jobs],
                   nthread=nthread, frequencies=[[(0, f0)] for _, _, f0 in starts], models=[cr.model] * len(jobs),
                   kicks=[kicks] * len(jobs), mappings=[mp for _, mp, _ in starts],
                   max_frequency_hz=FREQUENCY_CEILING_HZ)
    for i, (m0, _, _) in enumerate(starts):
        S.steer(i, mode_index=list(data.modes).index(m0))
    return S, starts


def run_jobs(dc: DriveConfig, course: Course, data: DriveData, jobs: list, cr: CourseRun, nthread: int = 0,
             progress=None) -> tuple[list, Log, list[dict]]:
    """Run ``jobs`` (controller, seed) closed loop in one batch: ``(recordings, log,
    metrics rows)``, one per job in order. Every simulation is stepped, read and steered
    on its own, so a job's results do not depend on the other jobs of the batch."""
    dt = dc.sim.control_dt
    every, steps, ground = cr.every, cr.steps, cr.ground
    modes = {m.name: m for m in dc.modes}
    names = list(data.modes)
    S, starts = _simulation(dc, course, data, jobs, cr, nthread)
    n, nd = len(jobs), steps // every
    log = Log.empty(n, nd)
    cur = [m0 for m0, _, _ in starts]
    last = [0.0] * n
    memos = [{} for _ in range(n)]
    loops = [SpeedLoop(dc.kp, dc.ki, FREQUENCY_CEILING_HZ, dc.max_rate_hz_s, f=f0) for _, _, f0 in starts]
    pos, quat = S.rec.a["torso_pos"], S.rec.a["torso_quat"]
    for d in range(nd):
        S.run(until=(d + 1) * every)
        k = S.k - 1  # the last sample
        t = float(S.k * dt)
        for i, (ctrl, _) in enumerate(jobs):
            x = float(pos[i, k, 0] - ground.x0)
            s = situation(course, t, x)
            v = one_cycle_speed(pos[i], quat[i], k, loops[i].f, dt, along_heading) if t > cr.sim.ramp_s + 0.5 else None
            log.t[i, d], log.command[i, d], log.segment[i, d] = t, s.speed, s.segment
            log.speed[i, d] = np.nan if v is None else v
            if not S.alive[i]:
                log.mode[i, d], log.frequency[i, d] = names.index(cur[i]), loops[i].f
                continue
            m = ctrl.decide(s, cur[i], last[i], memos[i])
            if m != cur[i]:
                cur[i], last[i] = m, t
                loops[i].reset()
                S.steer(i, mode=modes[m], mode_index=names.index(m))
            mapping, f_ff = data.curves[m].gait_at(s.speed)
            f = loops[i].update(f_ff, s.speed, v, every * dt)
            yaw = float(headings(quat[i, k][None])[0])
            S.steer(i, frequency_hz=f, mapping=mapping, turn=heading_turn(yaw, float(pos[i, k, 1] - ground.y0)))
            log.mode[i, d], log.frequency[i, d] = names.index(m), f
        if progress is not None:
            progress(S.k, steps)
    recs = S.recordings()
    rows = []
    for i, ((ctrl, seed), rec) in enumerate(zip(jobs, recs)):
        row = course_metrics(rec, log, i, course, ground, data, names)
        row.update(controller=ctrl.name, seed=seed)
        rows.append(row)
    return recs, log, rows


def drive_task(dc: DriveConfig, course: Course, data: DriveData, ctrl, seeds: list[int], nthread: int = 0) -> dict:
    """One controller on all its seeds, in one batch: the unit of work sent to a worker.
    It receives the configuration (with the robot's spec and model), the course, the data
    and the controller themselves, never a name or a path to resolve; returns the jobs'
    ``jobs``, ``recordings``, ``log`` and ``metrics``."""
    jobs = [(ctrl, int(s)) for s in seeds]
    cr = course_run(dc, course, ground_build(dc, data))
    recs, log, rows = run_jobs(dc, course, data, jobs, cr, nthread=nthread)
    return {"jobs": [(ctrl.name, s) for _, s in jobs], "recordings": recs, "log": log, "metrics": rows}


def _map(map_tasks, tasks: list, progress):
    """``map_tasks`` over the drive's tasks; ``progress(finished tasks, tasks)`` as each
    finishes when the mapper reports it (:class:`cpg_mj.scale.cluster.TaskMapper`), else
    once at the end."""
    if progress is not None and getattr(map_tasks, "takes_progress", False):
        return map_tasks(drive_task, tasks, progress=progress)
    parts = list(map_tasks(drive_task, tasks))
    if progress is not None:
        progress(len(parts), len(tasks))
    return parts


def run_course(dc: DriveConfig, course: Course, data: DriveData, ctrls: list, nthread: int = 0,
               progress=None, seeds=None, map_tasks=None) -> dict:
    """Run every controller on every seed (``seeds``, default 0 .. ``dc.seeds`` - 1), closed
    loop, in one batch (see the module docstring).

    With ``map_tasks`` (``map_tasks(fn, argument tuples) -> results``, a Dask cluster's),
    each controller with all its seeds is one task (:func:`drive_task`) and ``progress``
    counts finished tasks; the results are assembled in the same job order and are the
    same, bit for bit, as in one batch here."""
    cr = course_run(dc, course, ground_build(dc, data))
    seeds = list(range(dc.seeds)) if seeds is None else [int(x) for x in seeds]
    jobs = [(c, s) for c in ctrls for s in seeds]
    if map_tasks is None:
        recs, log, rows = run_jobs(dc, course, data, jobs, cr, nthread=nthread, progress=progress)
    else:
        parts = _map(map_tasks, [(dc, course, data, c, seeds) for c in ctrls], progress)
        if [j for p in parts for j in p["jobs"]] != [(c.name, s) for c, s in jobs]:
            raise RuntimeError("drive tasks returned their jobs out of order")
        recs = [r for p in parts for r in p["recordings"]]
        log = Log.concatenate([p["log"] for p in parts])
        rows = [r for p in parts for r in p["metrics"]]
    return {"jobs": [(c.name, s) for c, s in jobs], "recordings": recs, "log": log, "metrics": rows,
            "course": course, "ground": cr.ground, "model": cr.model, "data": data, "sim": cr.sim,
            "names": list(data.modes)}


def course_metrics(rec, log: Log, i: int, course: Course, ground, data: DriveData, names) -> dict:
    """Falls, completion, energy per metre, tracking and switches of simulation ``i``."""
    t = np.asarray(rec.t)
    dt = float(t[1] - t[0])
    pos = np.asarray(rec.torso_pos)
    x = pos[:, 0] - ground.x0
    done = np.flatnonzero(course.finished(t, x))
    end = int(done[0]) if done.size else len(t) - 1
    rel = pos.copy()
    rel[:, 2] -= ground.height(pos[:, 0])  # height above the ground under the torso
    fell_at, reason = detect_fall(dataclasses.replace(rec, torso_pos=rel), rec.standing_height)
    fell = fell_at is not None and fell_at <= t[end]
    completed = bool(done.size) and not fell
    sel = (t >= SETTLE_S) & (np.arange(len(t)) <= end)
    whole = _work_and_path(rec, t, pos, sel, dt)
    work, path = whole["work_j"], whole["path_m"]
    v = physics_moving_speed(pos, rec.torso_quat, dt, 1.0)
    seg = course.segment_at(t, x)
    cmd = np.array([s.speed_mps for s in course.segments])[seg]
    err = (v - cmd)[sel]
    err = err[np.isfinite(err)]
    side = (pos[:, 1] - ground.y0)[sel]  # off the course's centre line, m (+: to the left)
    dsel = (log.t[i] >= SETTLE_S) & (log.t[i] <= t[end] + 1e-9)
    modes = [names[j] for j in log.mode[i]]
    unreached = sum(not data.curves[m].reaches(c) for m, c, ok in zip(modes, log.command[i], dsel) if ok)
    vm, vc = log.speed[i][dsel], log.command[i][dsel]
    off = np.isfinite(vm) & (np.abs(vm - vc) > np.maximum(0.05, 0.2 * vc))
    every = float(np.median(np.diff(log.t[i]))) if log.t.shape[1] > 1 else DECISION_S
    return {
        "upright": not fell, "fell_at": fell_at if fell else None, "fall_reason": reason if fell else "",
        "completed": completed, "finish_s": float(t[end]) if done.size else None,
        "switches": int(np.sum(log.mode[i][1:] != log.mode[i][:-1])), "path_m": path, "work_j": work,
        "energy_per_m_j": work / path if path > 0.01 else math.inf,
        "tracking_rms_mps": float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
        "unreached_s": float(unreached * every), "off_speed_s": float(np.sum(off) * every),
        "off_line_rms_m": float(np.sqrt(np.mean(side**2))) if side.size else math.nan,
        "off_line_max_m": float(np.max(np.abs(side))) if side.size else math.nan,
        "modes_used": sorted(set(m for m, ok in zip(modes, dsel) if ok)),
        "segments": [_work_and_path(rec, t, pos, sel & (seg == j), dt) for j in range(len(course.segments))],
    }


def _work_and_path(rec, t, pos, on, dt: float) -> dict:
    """Work and path of the samples ``on`` (the run's after the settling, or one segment's)."""
    if np.count_nonzero(on) < 2:
        return {"work_j": 0.0, "path_m": 0.0}
    return {"work_j": float(np.trapezoid(np.asarray(rec.power)[on], t[on])),
            "path_m": path_length(pos[on], np.asarray(rec.torso_quat)[on], dt)}


def aggregate_metrics(rows: list[dict]) -> list[dict]:
    """Per controller: falls, completions, means over seeds, and the paired 95% interval of
    its energy per metre minus the selector's (seeds both completed), with the seeds that
    would separate the two at this spread (:func:`~cpg_mj.metrics.confidence.difference`:
    the seeds it has once they are separated)."""
    by = {}
    for r in rows:
        by.setdefault(r["controller"], []).append(r)
    sel = {r["seed"]: r for r in by.get("selector", [])}
    out = []
    for name, rs in by.items():
        e = [r["energy_per_m_j"] for r in rs]
        row = {
            "controller": name, "seeds": len(rs), "falls": sum(not r["upright"] for r in rs),
            "completed": sum(r["completed"] for r in rs),
            "switches": float(np.mean([r["switches"] for r in rs])),
            "energy_per_m_j": float(np.mean(e)), "energy_per_m_ci95": t_interval(e)[1],
            "tracking_rms_mps": float(np.mean([r["tracking_rms_mps"] for r in rs])),
            "unreached_s": float(np.mean([r["unreached_s"] for r in rs])),
            "off_speed_s": float(np.mean([r["off_speed_s"] for r in rs])),
            "off_line_rms_m": float(np.mean([r["off_line_rms_m"] for r in rs])),
            "off_line_max_m": float(np.max([r["off_line_max_m"] for r in rs])),
            "modes_used": sorted({m for r in rs for m in r["modes_used"]}),
            "segment_energy_per_m_j": _segment_means(rs),
        }
        if name != "selector" and sel:
            both = [r for r in rs if r["completed"] and r["seed"] in sel and sel[r["seed"]]["completed"]]
            d = difference(name, [r["energy_per_m_j"] for r in both],
                           "selector", [sel[r["seed"]]["energy_per_m_j"] for r in both])
            m, h = d.mean, d.half_width
            row["minus_selector_j_per_m"] = [m, h]
            row["seeds_to_separate"] = d.seeds_needed  # the seeds a paired comparison needs at this spread
            row["verdict"] = ("did not complete" if row["completed"] < len(rs) else
                              "selector cheaper" if m - h > 0 else "selector dearer" if m + h < 0 else "tie")
        out.append(row)
    return out


def _segment_means(rs: list[dict]) -> list[list[float] | None]:
    """Per segment, the mean over seeds of its ``[energy per metre, path]`` (J/m, m);
    None where a seed did not cross it (or a run that does not record segments)."""
    if not all("segments" in r for r in rs):
        return []
    out = []
    for j in range(len(rs[0]["segments"])):
        got = [r["segments"][j] for r in rs]
        ok = all(g["path_m"] > 0.01 for g in got)
        out.append([float(np.mean([g["work_j"] / g["path_m"] for g in got])),
                    float(np.mean([g["path_m"] for g in got]))] if ok else None)
    return out


def oracle(agg: list[dict]) -> dict | None:
    """What choosing among fixed modes per segment saves on a course: on each segment the
    cheapest fixed mode that completed in every seed, switching for free, against the best
    such fixed mode, both as the path-weighted mean of their segments' energy per metre
    (not a bound on the selector, whose gait changes within a segment). None when no fixed
    mode completed with every segment measured."""
    done = [r for r in agg if r["controller"].startswith("fixed ") and r.get("verdict") != "did not complete"
            and r.get("segment_energy_per_m_j") and all(e is not None for e in r["segment_energy_per_m_j"])]
    if not done:
        return None

    def mean(cells):
        return sum(e * m for e, m in cells) / sum(m for _, m in cells)

    nseg = len(done[0]["segment_energy_per_m_j"])
    picks = [min(done, key=lambda r: r["segment_energy_per_m_j"][j][0]) for j in range(nseg)]
    best = min(done, key=lambda r: mean(r["segment_energy_per_m_j"]))
    return {"per_segment": [r["controller"] for r in picks],
            "energy_per_m_j": mean([r["segment_energy_per_m_j"][j] for j, r in enumerate(picks)]),
            "best_fixed": best["controller"], "best_fixed_energy_per_m_j": mean(best["segment_energy_per_m_j"])}


def summary(agg: list[dict]) -> dict:
    """Whether the selector completed everywhere and beat every fixed mode that completed."""
    sel = next(r for r in agg if r["controller"] == "selector")
    fixed = [r for r in agg if r["controller"].startswith("fixed ")]
    done = [r for r in fixed if r["verdict"] != "did not complete"]
    best = min(done, key=lambda r: r["energy_per_m_j"]) if done else None
    return {"selector_falls": sel["falls"], "selector_completed": sel["completed"], "seeds": sel["seeds"],
            "fixed_completing": [r["controller"] for r in done],
            "beats_every_completing_fixed_mode": bool(done) and sel["falls"] == 0 and sel["completed"] == sel["seeds"]
            and all(r["verdict"] == "selector cheaper" for r in done),
            "best_fixed": best["controller"] if best else None,
            "versus_best_fixed": best["verdict"] if best else None,
            "best_fixed_seeds_to_separate": best.get("seeds_to_separate") if best else None, "oracle": oracle(agg)}


# ------------------------------------------------------------------------------ the study
def drive(dc: DriveConfig, say=None, nthread: int = 0, progress=None, map_tasks=None) -> dict:
    """The whole drive of ``dc`` (writes nothing): inputs checked, then :func:`run_course`
    (with ``map_tasks``: one task per controller, the same results).

    Returns:
        :func:`run_course`'s dict, plus ``settings`` (what ``drive.json`` records).
    """
    course, data, ctrls = prepare(dc)
    if say is not None:
        say(f"drive: {len(ctrls)} controllers x {dc.seeds} seeds on {course.name} "
            f"({course.length_m:.1f} m, up to {course.time_limit_s():.0f} s)"
            + (f", {len(ctrls)} tasks (one per controller)" if map_tasks is not None else ""))
    res = run_course(dc, course, data, ctrls, nthread=nthread, progress=progress, map_tasks=map_tasks)
    res["settings"] = {"course": course.name, "data": str(dc.data or shipped_path(dc.sim.robot_name)),
                       "transitions": dc.transitions, "dwell_s": dc.dwell_s, "blend_cycles": dc.blend_cycles,
                       "max_rate_hz_s": dc.max_rate_hz_s, "kp": dc.kp, "ki": dc.ki,
                       "thresholds": list(dc.thresholds), "seeds": dc.seeds,
                       "ground_build": ground_build(dc, data), "decision_s": DECISION_S,
                       "settle_s": SETTLE_S, "safe_pairs": sorted(f"{a}->{b}" for a, b in data.safe),
                       "config": config_dict(dc)}
    return res
