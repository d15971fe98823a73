"""The per-mode videos of an evaluation, rendered and encoded on every core.

Each video is an independent job: the
recorded poses (``qpos``) and times (``t``) of one run, the robot's spec (with its
compiled model: the worker looks nothing up by name) and the output path go to a worker
process, which renders the frames (:class:`cpg_mj.output.render.Camera`,
its own EGL context), encodes them (:func:`cpg_mj.output.render.write_video`, the same encoder
settings as the one-job path) and sends back the frames of the contact sheet. So the
videos and the sheet are the same bytes whatever the number of jobs (tested).

Workers are started with the ``spawn`` context: a fresh interpreter, where ``MUJOCO_GL``
(and, with several workers, ``LP_NUM_THREADS``) are set before MuJoCo is imported and
before Mesa creates its screen. Mesa's llvmpipe renders with one thread per core by
default; with one worker per core that oversubscribes the machine, so the workers share
the cores out (one rasteriser thread each with a worker per core) unless the user set
``LP_NUM_THREADS``. The thread count does not change the pixels (measured, and tested
through the byte comparison).

With ``jobs == 1`` the videos are made in this process, one after another, exactly as
before. Rendering reads copies of the recorded poses and never changes a simulation.
"""

from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np

from cpg_mj.output import render
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.util.errors import ParameterError

SHEET_FRAMES = 6
"""Frames per mode on the contact sheet."""


def default_jobs() -> int:
    """Video workers by default: one per core."""
    return max(1, os.cpu_count() or 1)


@dataclasses.dataclass(frozen=True)
class VideoJob:
    """One video to make: everything a worker process needs, all picklable.

    Attributes:
        robot: the :class:`~cpg_mj.robots.spec.RobotSpec` (it pickles with its compiled
            model, so a worker process needs no description file and no registry).
        name: the mode's name (the on-screen label and the sheet's row).
        t: recorded times, s (samples,).
        qpos: recorded poses (samples, nq).
        path: the mp4 to write (atomically).
        settle_s: the contact sheet's frames span ``settle_s`` .. the end of the run.
        width, height, fps: video size and frame rate.
    """

    robot: RobotSpec
    name: str
    t: np.ndarray
    qpos: np.ndarray
    path: str
    settle_s: float = 0.0
    width: int = render.WIDTH
    height: int = render.HEIGHT
    fps: float = render.FPS

    def __post_init__(self):
        if not isinstance(self.robot, RobotSpec):
            raise ParameterError(f"robot must be a RobotSpec, got {type(self.robot).__name__}")
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"name must be a non-empty string, got {self.name!r}")
        t, q = np.asarray(self.t), np.asarray(self.qpos)
        if t.ndim != 1 or t.size == 0:
            raise ParameterError(f"t must be a non-empty 1-d array, got shape {t.shape}")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise ParameterError(f"qpos must have shape (len(t), nq) = ({t.size}, nq), got {q.shape}")
        for f in ("width", "height"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 16:
                raise ParameterError(f"{f} must be an integer >= 16, got {v!r}")
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise ParameterError(f"fps must be a finite number > 0, got {self.fps!r}")


@dataclasses.dataclass(frozen=True)
class VideoResult:
    """What making one video produced.

    Attributes:
        name: the mode's name.
        frames: number of video frames written.
        sheet: the contact sheet's frames, (H, W, 3) uint8 each.
        seconds: wall time of this video (render + encode + sheet frames).
    """

    name: str
    frames: int
    sheet: list
    seconds: float


def sheet_indices(t: np.ndarray, settle_s: float, n: int = SHEET_FRAMES) -> np.ndarray:
    """Sample indices of the contact sheet's ``n`` frames, evenly from ``settle_s`` to the end."""
    t = np.asarray(t)
    times = np.linspace(settle_s, t[-1], n)
    return np.searchsorted(t, times).clip(0, t.size - 1)


def make_video(job: VideoJob, camera: render.Camera) -> VideoResult:
    """Render and encode ``job``'s video with ``camera``; return the sheet's frames too."""
    t0 = time.perf_counter()
    rec = {"t": np.asarray(job.t), "qpos": np.asarray(job.qpos)}
    n = render.write_video(camera, rec, job.path, job.name, fps=job.fps)
    sheet = [camera.frame(rec["qpos"][k], f"{job.name} {rec['t'][k]:.1f}s")
             for k in sheet_indices(rec["t"], job.settle_s)]
    return VideoResult(job.name, n, sheet, time.perf_counter() - t0)


def _camera_for(robot: RobotSpec, width: int, height: int) -> render.Camera:
    return render.Camera(robot.load_model(), robot.camera, width=width, height=height)


# ----------------------------------------------------------------- worker processes
_WORKER_CAMERAS: dict = {}
_WORKER_ROBOTS: list = []


def _init_worker(gl_backend: str, lp_threads: str | None, robots: list | None = None) -> None:
    """Runs first in each spawned worker, before MuJoCo is imported there. ``robots``: the
    specs of the jobs, sent once per worker (a spec pickles with its compiled model, tens
    of MB for a meshed robot), not once per video."""
    import signal

    _WORKER_ROBOTS[:] = robots or []

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle (abort)
    os.environ["MUJOCO_GL"] = gl_backend
    if lp_threads is not None:
        os.environ["LP_NUM_THREADS"] = lp_threads


def _without_robot(job: VideoJob) -> VideoJob:
    out = copy.copy(job)
    object.__setattr__(out, "robot", None)  # the worker has the spec (:func:`_init_worker`)
    return out


def _worker_make(robot_index: int, job: VideoJob) -> VideoResult:
    robot = _WORKER_ROBOTS[robot_index]
    object.__setattr__(job, "robot", robot)
    key = (robot_index, job.width, job.height)
    cam = _WORKER_CAMERAS.get(key)
    if cam is None:
        cam = _WORKER_CAMERAS[key] = _camera_for(robot, job.width, job.height)
    return make_video(job, cam)


def worker_lp_threads(workers: int) -> str | None:
    """``LP_NUM_THREADS`` for each of ``workers`` workers: the user's if set, else the cores
    shared out (1 with a worker per core; more when there are fewer videos than cores)."""
    if "LP_NUM_THREADS" in os.environ:
        return os.environ["LP_NUM_THREADS"]
    return str(max(1, default_jobs() // workers)) if workers > 1 else None


class VideoRun:
    """Makes a list of videos, in this process (``jobs == 1``) or in ``jobs`` workers.

    :meth:`start` launches the workers and returns at once, so the caller can write plots
    and recordings meanwhile; :meth:`finish` waits and returns the results in job order.
    CPU use over the whole phase (this process and every waited-for child, ffmpeg
    included) is in :attr:`stats` after :meth:`finish`.
    """

    def __init__(self, jobs_list: list[VideoJob], jobs: int | None = None, say=lambda s: None):
        jobs = default_jobs() if jobs is None else jobs
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ParameterError(f"jobs must be an integer >= 1, got {jobs!r}")
        self.todo = list(jobs_list)
        self.jobs = max(1, min(jobs, len(self.todo)))
        self.say = say
        self.pool = None
        self.futures = []
        self.stats: dict = {}
        self._t0 = self._c0 = None

    def start(self) -> VideoRun:
        """Launch the workers (``jobs > 1``); with one job nothing happens until :meth:`finish`."""
        if self.jobs > 1:
            self._t0, self._c0 = time.perf_counter(), _cpu_seconds()
            robots, index = [], {}
            for j in self.todo:
                if id(j.robot) not in index:
                    index[id(j.robot)] = len(robots)
                    robots.append(j.robot)
            try:
                ctx = multiprocessing.get_context("spawn")
                self.pool = concurrent.futures.ProcessPoolExecutor(
                    max_workers=self.jobs, mp_context=ctx, initializer=_init_worker,
                    initargs=(os.environ.get("MUJOCO_GL", "egl"), worker_lp_threads(self.jobs), robots))
                self.futures = [self.pool.submit(_worker_make, index[id(j.robot)], _without_robot(j))
                                for j in self.todo]
            except (OSError, RuntimeError) as e:  # no processes or semaphores here
                self._fallback(e)
        return self

    def _fallback(self, why) -> None:
        print(f"cpg-mj: video workers unavailable ({' '.join(str(why).split())}); "
              "rendering the videos in this process", file=sys.stderr)
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        self.pool, self.futures, self.jobs = None, [], 1

    def finish(self) -> list[VideoResult]:
        """Wait for every video; returns one :class:`VideoResult` per job, in order."""
        if self._t0 is None:
            self._t0, self._c0 = time.perf_counter(), _cpu_seconds()
        results: list[VideoResult | None] = [None] * len(self.todo)
        try:
            if self.pool is not None:
                try:
                    for i, f in enumerate(self.futures):
                        results[i] = f.result()
                        self.say(f"wrote {_rel(self.todo[i].path)} ({i + 1}/{len(self.todo)}, "
                                 f"{self.jobs} video jobs)")
                except (concurrent.futures.process.BrokenProcessPool, render.RenderUnavailable) as e:
                    self._fallback(e)
            left = [i for i, r in enumerate(results) if r is None]
            if left:
                cam = _camera_for(self.todo[left[0]].robot, self.todo[left[0]].width, self.todo[left[0]].height)
                try:
                    for i in left:
                        self.say(f"rendering {_rel(self.todo[i].path)} ({i + 1}/{len(self.todo)})")
                        results[i] = make_video(self.todo[i], cam)
                finally:
                    cam.close()
        except BaseException:
            self.abort()
            raise
        finally:
            if self.pool is not None:
                self.pool.shutdown(wait=True, cancel_futures=True)  # reaps the workers: their CPU counts
                self.pool = None
        wall = time.perf_counter() - self._t0
        cpu = _cpu_seconds() - self._c0
        cores = os.cpu_count() or 1
        self.stats = {"jobs": self.jobs, "videos": len(results), "frames": sum(r.frames for r in results),
                      "wall_s": wall, "cpu_s": cpu, "cores": cores,
                      "cores_busy": cpu / (wall * cores) if wall > 0 else None,
                      "lp_num_threads": worker_lp_threads(self.jobs) if self.jobs > 1
                      else os.environ.get("LP_NUM_THREADS"),
                      "load_average_1min": os.getloadavg()[0]}
        return results


    def abort(self) -> None:
        """Stop now: cancel the videos not started and end the workers (an error or Ctrl-C
        elsewhere). A video cut short leaves only its hidden temporary file."""
        if self.pool is None:
            return
        pool, self.pool = self.pool, None
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its waited-for children (and theirs)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _rel(path) -> str:
    p = Path(path)
    return f"{p.parent.name}/{p.name}"


def make_videos(jobs_list: list[VideoJob], jobs: int | None = None, say=lambda s: None):
    """Make every video (see :class:`VideoRun`); returns ``(results, stats)``."""
    run = VideoRun(jobs_list, jobs, say).start()
    results = run.finish()
    return results, run.stats
