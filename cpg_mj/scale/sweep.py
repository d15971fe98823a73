"""Parameter sweeps: which mode wins for which parameters (``cpg-mj sweep``).

This module runs the points on Dask; :mod:`cpg_mj.scale.grid` parses grid files and hashes
points, :mod:`cpg_mj.scale.sweep_table` builds the table and summary, and the heat map is
:func:`cpg_mj.scale.sweep_table.sweep_heatmap`.

``cpg-mj sweep --grid FILE.toml [--scheduler ADDRESS] [--out DIR] [--workers N]`` runs
:func:`cpg_mj.studies.evaluate.run_evaluation` (all 8 modes x seeds in one
:class:`mujoco.batch.Batch`, no video) at every point of a parameter grid on Dask
distributed, and writes one table with ``evaluate``'s scores per point and mode.

Grid file
---------

A TOML file with two tables, ``[fixed]`` (settings shared by every point) and
``[sweep]`` (swept parameters, each a non-empty list of values). The grid is the
Cartesian product of the ``[sweep]`` lists, in file order (the first parameter varies
slowest)::

    [fixed]
    robot = "quadruped"
    seconds = 6.0
    seeds = 2
    weights.energy = 0.5          # dotted keys, or [fixed.weights] sub-tables

    [sweep]
    frequency_hz = [1.5, 2.0, 2.5]
    mapping.hip_amplitude = [0.15, 0.25, 0.35]

Parameter names, the same in both tables (found from the dataclasses, so a field added
to one of them is sweepable at once):

* the run and the robot's physics, :class:`cpg_mj.sim.config.SimConfig`: ``robot``,
  ``seconds``, ``frequency_hz``, ``control_hz``, ``ramp_s``, ``qpos_noise_rad``,
  ``phase_noise_rad``, ``state_noise``, ``settle_cycles``, ``friction``,
  ``added_mass_kg``;
* the evaluation, :class:`cpg_mj.evaluate.EvalConfig`: ``seeds`` (seeds 0 .. N-1),
  ``settle_s``;
* the network, ``cpg.<field>`` of :class:`cpg_mj.network.params.CPGParams`: ``cpg.A``,
  ``cpg.B``, ``cpg.eps``, ``cpg.k``, ``cpg.dt``, ``cpg.dead_zone``,
  ``cpg.dead_zone_width``, ``cpg.tau``, ``cpg.rg_init``, ``cpg.cpg_init``;
* the leg mapping, ``mapping.<field>`` of :class:`cpg_mj.robots.legs.LegMapping`:
  ``mapping.hip_amplitude``, ``mapping.knee_lift``, ``mapping.duty_factor`` (a field
  not given keeps the robot's own default);
* the score weights, ``weights.<term>``: ``weights.stability``, ``weights.energy``,
  ``weights.speed``, ``weights.gait`` (a term not given keeps its default).

Anything not given has its ``cpg-mj evaluate`` default. The whole grid is checked before
any work: every point's :class:`~cpg_mj.evaluate.EvalConfig` is built (so the
dataclasses' own validation applies), its network step is checked and each robot /
control rate is checked once (:func:`cpg_mj.sim.backends.check_run`); an
unknown parameter, a wrong type, a value out of range, a ``[sweep]`` entry that is not a
list, a repeated value or malformed TOML is a :class:`GridError`: one line, nothing
written.

Output folder (default ``results/sweep-<grid file stem>``)
---------------------------------------------------------

::

    grid.toml                  a copy of the grid file
    sweep.json                 the resolved grid: points, hashes, versions, status
    points/<hash>.json         one per finished point: its config and evaluate's rows
    results.csv, results.jsonl one row per (point, mode), written when all are done
    summary.txt, summary.json  which mode wins where
    winners.png                heat map of the winning mode over two swept parameters

Every file is written atomically (:mod:`cpg_mj.util.io`); a point file is written by the
client as soon as its task finishes, so the workers need no shared file system.

Resumption and hashing: a point is identified by the SHA-256 (first 16 hex digits) of
its full resolved configuration (every field of SimConfig, CPGParams, LegMapping,
Weights, seeds and settle_s, after defaults and type conversion, so ``seconds = 3`` and
``3.0`` are the same point) plus the cpg_mj and MuJoCo versions and the hashes of the
robot's model files. Rerunning a command skips every point whose file exists and holds
that hash and configuration; a changed parameter (or version, or model) gives new
hashes, and the table only ever holds the rows of the current grid's hashes. Point
files of other grids stay in ``points/`` (a cache) and are never read into the table.
A lock file keeps two sweeps from writing one folder at once; temporary files left by a
killed run are removed at the next start (only :func:`cpg_mj.util.io.atomic_path`'s exact
names for the files a sweep writes; nothing else in the folder is touched). ``--out``
must be new, empty, or a sweep's folder.

Failures and interrupts: a point whose task raises is recorded in ``sweep.json``
(``failed``: number, hash, values, one-line reason) and ``summary.txt``; the other points
finish; the status is ``complete``, ``partial`` (some failed) or ``failed`` (all), and
``cpg-mj sweep`` exits 1 when any failed. SIGINT (also Ctrl-C on the process group; the
local workers ignore SIGINT) cancels the remaining tasks, sets the status to
``interrupted`` and exits 130 with one line; finished point files are kept.

Table columns: the swept parameters (by name), ``point`` (the hash), ``mode``, ``rank``
(evaluate's ranking at that point), ``winner`` (True for the selected mode), then every
field of :func:`cpg_mj.evaluate.mode_row` (``score``, ``score_std``, the terms,
``upright``, ``fell_at``, ``forward_speed_mps``, ``cost_of_transport``, ...), its
``spread`` dict flattened to ``spread.<field>``. CSV writes lists as JSON, floats with
``repr`` (``inf``, ``nan``), ``None`` as empty; JSON lines write non-finite floats as the
strings ``"inf"``, ``"-inf"``, ``"nan"`` (as ``scores.json`` does).

Execution: a :class:`distributed.LocalCluster` of worker processes (one thread each,
one per core unless ``--workers``) or the scheduler at ``--scheduler`` (whose workers
must have cpg_mj installed). One task is one grid point. A task's batch runs on one
thread (``nthread=1``) when there are several workers or worker threads, else on all
cores; scores do not depend on it.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import fcntl
import json
import os
import re
import signal
import socket
import sys
import threading
import time
import uuid
from pathlib import Path

from cpg_mj.output.provenance import versions
from cpg_mj.robots.registry import robot_fingerprint
from cpg_mj.scale.cluster import ClusterError, connect, quietly_close, task_threads
from cpg_mj.scale.grid import (
    HASH_LEN,
    MAX_POINTS,
    Grid,
    GridError,
    Point,
    config_json,
    environment,
    format_value,
    load_grid,
    parse_grid,
    point_hash,
    resolve,
)
from cpg_mj.scale.sweep_table import LEAD_COLUMNS, TABLE_CSV, TABLE_JSONL, build_table, summarize, write_table
from cpg_mj.scale.sweep_table import sweep_heatmap as heatmap
from cpg_mj.selection.evaluation import Progress
from cpg_mj.studies.evaluate import run_evaluation
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.io import json_safe

__all__ = ["run_sweep", "load_grid", "parse_grid", "Grid", "Point", "GridError", "SweepError", "SweepInterrupted",
           "SweepResult", "build_table", "summarize", "write_table", "heatmap", "config_json", "environment",
           "point_hash", "resolve", "default_out", "check_out", "HASH_LEN", "MAX_POINTS"]

POINTS = "points"
LOCK = ".sweep.lock"
HEATMAP = "winners.png"


class SweepError(ClusterError, RuntimeError):
    """A sweep cannot run (no scheduler, no workers, folder in use)."""


class SweepInterrupted(SweepError):
    """The sweep was interrupted (SIGINT, Ctrl-C); finished points are kept."""

    exit_status = 130


def _without_robot(cfg):
    """``cfg`` with no robot in it: what a task carries, the spec travelling apart (scattered
    to the workers once, not pickled into every task)."""
    sim = copy.copy(cfg.sim)
    object.__setattr__(sim, "robot", None)
    out = copy.copy(cfg)
    object.__setattr__(out, "sim", sim)
    return out


def _with_robot(cfg, robot):
    """The configuration :func:`_without_robot` took the robot from, with ``robot`` back."""
    sim = copy.copy(cfg.sim)
    object.__setattr__(sim, "robot", robot)
    out = copy.copy(cfg)
    object.__setattr__(out, "sim", sim)
    return out


def _run_point(cfg, nthread: int, robot) -> dict:
    """One task: evaluate one grid point (all modes x seeds in one batch).

    ``cfg``: the point's configuration without its robot (:func:`_without_robot`);
    ``robot``: the point's :class:`~cpg_mj.robots.spec.RobotSpec` (with its compiled model
    and MJCF), so that a worker needs no copy of a description file or its model, and
    looks nothing up by name."""
    cfg = _with_robot(cfg, robot)
    t0 = time.time()
    try:
        res = run_evaluation(cfg, progress=False, nthread=nthread)
    except Exception as e:  # noqa: BLE001 - a failed point is a result: which one and why, not a traceback
        return {"error": io.shorten(f"{'' if isinstance(e, CpgMjError) else type(e).__name__ + ': '}{e}", 300),
                "wall_s": time.time() - t0, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    out = {"rows": json_safe(res.rows), "selected": res.selection.mode, "why": res.selection.why,
           "pareto": list(res.pareto), "wall_s": time.time() - t0,
           "worker": f"{socket.gethostname()}:{os.getpid()}", "nthread": nthread}
    if res.scenarios:  # the point paid for its scenarios: they are part of its result
        out["scenarios"] = json_safe(res.scenarios)
    return out


def read_point(path: Path, point: Point | None = None) -> dict | None:
    """A finished point's record, or None if the file is missing, corrupt or not this point's."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or not isinstance(rec.get("rows"), list) or not rec["rows"]:
        return None
    if point is not None and (rec.get("hash") != point.hash or rec.get("config") != point.config_json):
        return None
    return rec


OUTPUT_NAMES = ("grid.toml", "sweep.json", TABLE_CSV, TABLE_JSONL, "summary.txt", "summary.json", HEATMAP)
"""The files a sweep writes in its folder (besides ``points/<hash>.json``)."""


def _is_point_name(name: str) -> bool:
    return re.fullmatch(rf"[0-9a-f]{{{HASH_LEN}}}\.json", name) is not None


def _clean_temp(folder: Path, names) -> int:
    """Remove the temporaries a killed sweep left: exactly :func:`io.atomic_path`'s names
    of files a sweep writes (``names``), nothing else."""
    n = 0
    if folder.is_dir():
        for p in folder.iterdir():
            if p.is_file() and not p.is_symlink() and io.is_temporary(p, names):
                p.unlink(missing_ok=True)
                n += 1
    return n


class _Lock:
    def __init__(self, folder: Path):
        self.path = folder / LOCK
        self.f = None

    def __enter__(self):
        self.f = open(self.path, "a")
        try:
            fcntl.flock(self.f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.f.close()
            raise SweepError(f"another sweep is writing to {self.path.parent} (lock {self.path})") from None
        return self

    def __exit__(self, *exc):
        self.path.unlink(missing_ok=True)
        self.f.close()


def _failure_text(grid: Grid, failures: list[dict]) -> str:
    lines = [f"{len(failures)} of {len(grid.points)} point(s) failed (no point file; a rerun retries them):"]
    for f in sorted(failures, key=lambda f: f["point"]):
        ctx = ", ".join(f"{k} = {format_value(v)}" for k, v in f["params"].items())
        lines.append(f"  point {f['point']} ({ctx}): {f['error']}")
    return "\n".join(lines)


@contextlib.contextmanager
def _interrupt_guard():
    """SIGINT sets an event instead of raising anywhere; worker processes ignore SIGINT.

    Local worker processes ignore SIGINT (:func:`dask_setup`), so Ctrl-C on the terminal's
    process group reaches only this process, which stops the sweep at the next poll; one
    sent while the cluster starts is kept and acted on as soon as the cluster is up. Off
    the main thread nothing is changed.
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum, frame):
        if stop.is_set():  # a second Ctrl-C: stop waiting for the clean-up
            raise KeyboardInterrupt
        stop.set()

    # While the cluster starts, a SIGINT only sets the event (the workers ignore SIGINT
    # themselves, see dask_setup); it is acted on at the first poll, once the cluster is up.
    old = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        yield _Stop(stop, handler, old)
    finally:
        signal.signal(signal.SIGINT, old)


class _Stop:
    """The event of :func:`_interrupt_guard`; arms the handler once the workers exist."""

    def __init__(self, event, handler, old):
        self.event, self.handler, self.old, self.armed = event, handler, old, False

    def is_set(self) -> bool:
        if not self.armed:  # the first poll comes after the cluster has started
            signal.signal(signal.SIGINT, self.handler)
            self.armed = True
        return self.event.is_set()


@dataclasses.dataclass
class SweepResult:
    """What a sweep produced (also in its folder)."""

    out: Path
    grid: Grid
    records: dict[str, dict]
    rows: list[dict]
    columns: list[str]
    summary: dict
    summary_text: str
    computed: int
    skipped: int
    wall_s: float
    files: dict[str, Path]
    failed: list = dataclasses.field(default_factory=list)


def check_out(out: str | os.PathLike) -> Path:
    """Check before any work that ``out`` may hold a sweep: new, empty, or a sweep's folder.

    A sweep folder (one with ``sweep.json`` or ``points/``) is reused: finished points are
    kept and the sweep's own files replaced. Any other non-empty folder is refused, so a
    sweep never writes among files it did not make.
    """
    p = io.check_dir_creatable(out)
    if p.is_dir() and any(p.iterdir()) and not ((p / "sweep.json").is_file() or (p / POINTS).is_dir()):
        raise SweepError(f"folder {p} is not empty and is not a sweep's folder (no sweep.json): "
                         f"choose a new or empty folder")
    return p


def default_out(grid_path: str | os.PathLike) -> Path:
    return Path("results") / f"sweep-{Path(grid_path).stem}"


def run_sweep(grid: Grid, out: str | os.PathLike | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True) -> SweepResult:
    """Evaluate every point not finished yet, then write the table, summary and heat map."""
    t0 = time.time()
    out = check_out(default_out(grid.path) if out is None else out)
    out = io.ensure_dir(out)

    def log(msg):
        if progress:
            print(msg, file=sys.stderr, flush=True)

    with _Lock(out):
        points_dir = io.ensure_dir(out / POINTS)
        _clean_temp(out, OUTPUT_NAMES)
        _clean_temp(points_dir, _is_point_name)
        io.write_text(out / "grid.toml", grid.text)
        manifest = _manifest(grid, "running", scheduler)
        io.write_json(out / "sweep.json", manifest)
        records, pending = {}, []
        for p in grid.points:
            rec = read_point(points_dir / f"{p.hash}.json", p)
            if rec is None:
                pending.append(p)
            else:
                records[p.hash] = rec
        skipped = len(records)
        seeds = sorted({p.config.seeds for p in grid.points})
        nmodes = sorted({len(p.config.modes) for p in grid.points})
        head = (f"sweep: {len(grid.points)} points x {'/'.join(map(str, nmodes))} modes x {'/'.join(map(str, seeds))} seed(s); "
                f"{skipped} finished before, {len(pending)} to run")
        failures: list[dict] = []
        if pending:
            with _interrupt_guard() as stop:
                try:
                    client, cluster, where = connect(scheduler, workers, len(pending), log)
                    try:
                        nthread = task_threads(client)
                        log(f"{head} on {where} (batch threads per task: {nthread or 'all cores'})")
                        _compute(client, pending, nthread, points_dir, records,
                                 Progress(f"sweep {len(pending)} points", progress), failures, stop)
                    finally:
                        quietly_close(client, cluster)
                except KeyboardInterrupt:
                    finished = sum(p.hash in records for p in pending)
                    manifest.update(status="interrupted", computed=finished, skipped=skipped,
                                    failed=failures, wall_seconds=time.time() - t0)
                    io.write_json(out / "sweep.json", manifest)
                    raise SweepInterrupted(
                        f"sweep interrupted: {finished} of {len(pending)} point(s) finished and kept in "
                        f"{points_dir}; rerun the same command to resume") from None
        else:
            log(head)
        ok = tuple(p for p in grid.points if p.hash in records)
        files = {}
        if ok:
            sub = dataclasses.replace(grid, points=ok)
            rows, columns = build_table(sub, records)
            files.update(write_table(out, rows, columns))
            summary, text = summarize(sub, rows)
            if failures:
                text += "\n" + _failure_text(grid, failures)
            files["summary.txt"] = io.write_text(out / "summary.txt", text + "\n")
            files["summary.json"] = io.write_json(out / "summary.json", {**summary, "failed": failures})
            files[HEATMAP] = heatmap(sub, rows, out / HEATMAP)
        else:
            rows, columns, summary = [], list(grid.swept) + list(LEAD_COLUMNS), {"points": 0, "failed": failures}
            text = _failure_text(grid, failures)
            files["summary.txt"] = io.write_text(out / "summary.txt", text + "\n")
            files["summary.json"] = io.write_json(out / "summary.json", summary)
        wall = time.time() - t0
        status = "complete" if not failures else ("failed" if not ok else "partial")
        manifest.update(status=status, computed=len(pending) - len(failures), skipped=skipped, failed=failures,
                        wall_seconds=wall, files=sorted(str(Path(f).relative_to(out)) for f in files.values()))
        io.write_json(out / "sweep.json", manifest)
    return SweepResult(out, grid, records, rows, columns, summary, text, len(pending) - len(failures), skipped, wall,
                       files, failures)


def _compute(client, pending, nthread, points_dir, records, bar, failures=None, stop=None) -> None:
    """Run the pending points; write each point file as its task finishes.

    A point whose task fails is appended to ``failures`` (its number, hash, values and
    the one-line reason); the others go on. ``stop`` (a :class:`threading.Event`, set by
    the SIGINT handler of :func:`run_sweep`) cancels everything not finished.
    """
    from distributed import wait

    token = uuid.uuid4().hex[:8]
    futures = {}
    specs = {}  # each robot's spec (and compiled model) is sent to the workers once
    for p in pending:
        spec = p.config.sim.robot
        ident = json.dumps(robot_fingerprint(spec), sort_keys=True)
        if ident not in specs:
            specs[ident] = client.scatter(spec, broadcast=True)
        f = client.submit(_run_point, _without_robot(p.config), nthread, specs[ident],
                          key=f"cpg-mj-point-{p.hash}-{token}", pure=False)
        futures[f] = p
    done = 0
    bar(0, len(pending))
    left = set(futures)
    try:
        while left:
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            try:  # short waits, so that an interrupt is seen within a quarter second
                wait(list(left), timeout=0.25, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for fut in [f for f in futures if f in left and f.done()]:
                left.discard(fut)
                p = futures[fut]
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001 - the worker died, or the task could not run there
                    res = {"error": io.shorten(f"{type(e).__name__}: {e}", 300)}
                fut.release()
                done += 1
                if "error" in res:
                    if failures is not None:
                        failures.append({"point": p.index + 1, "hash": p.hash, "params": p.values,
                                         "error": res["error"]})
                    bar(done, len(pending))
                    continue
                rec = {"hash": p.hash, "params": p.values, "config": p.config_json,
                       "env": environment(p.config.sim.robot), "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                       **res}
                io.write_json(points_dir / f"{p.hash}.json", json_safe(rec))
                records[p.hash] = json.loads(json.dumps(json_safe(rec)))
                bar(done, len(pending))
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def _manifest(grid: Grid, status: str, scheduler) -> dict:
    return json_safe({
        "status": status,
        "grid_file": str(grid.path),
        "fixed": grid.fixed,
        "sweep": grid.swept,
        "points": [{"hash": p.hash, "params": p.values} for p in grid.points],
        "scheduler": scheduler or "local",
        "command": sys.argv,
        "versions": versions(),
    })



