"""Parameter sweeps: which mode wins for which parameters (``cpg-mj sweep``).

``cpg-mj sweep --grid FILE.toml [--scheduler ADDRESS] [--out DIR] [--workers N]`` runs
:func:`cpg_mj.evaluate.run_evaluation` (all 8 modes x seeds in one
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

* the run and the robot's physics, :class:`cpg_mj.sim.SimConfig`: ``robot``,
  ``seconds``, ``frequency_hz``, ``control_hz``, ``ramp_s``, ``qpos_noise_rad``,
  ``phase_noise_rad``, ``state_noise``, ``settle_cycles``, ``friction``,
  ``added_mass_kg``;
* the evaluation, :class:`cpg_mj.evaluate.EvalConfig`: ``seeds`` (seeds 0 .. N-1),
  ``settle_s``;
* the network, ``cpg.<field>`` of :class:`cpg_mj.params.CPGParams`: ``cpg.A``,
  ``cpg.B``, ``cpg.eps``, ``cpg.k``, ``cpg.dt``, ``cpg.dead_zone``,
  ``cpg.dead_zone_width``, ``cpg.tau``, ``cpg.rg_init``, ``cpg.cpg_init``;
* the leg mapping, ``mapping.<field>`` of :class:`cpg_mj.legs.LegMapping`:
  ``mapping.hip_amplitude``, ``mapping.knee_lift``, ``mapping.duty_factor`` (a field
  not given keeps the robot's own default);
* the score weights, ``weights.<term>``: ``weights.stability``, ``weights.energy``,
  ``weights.speed``, ``weights.gait`` (a term not given keeps its default).

Anything not given has its ``cpg-mj evaluate`` default. The whole grid is checked before
any work: every point's :class:`~cpg_mj.evaluate.EvalConfig` is built (so the
dataclasses' own validation applies), its network step is checked and each robot /
control rate is checked once (:func:`cpg_mj.sim.check_run`); an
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

Every file is written atomically (:mod:`cpg_mj.io`); a point file is written by the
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
killed run are removed at the next start.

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

import dataclasses
import difflib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

from . import __version__, io
from .errors import CpgMjError
from .metrics import json_safe

HASH_LEN = 16
POINTS = "points"
LOCK = ".sweep.lock"
TABLE_CSV = "results.csv"
TABLE_JSONL = "results.jsonl"
HEATMAP = "winners.png"
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


class GridError(CpgMjError, ValueError):
    """A grid file is malformed, names an unknown parameter or holds an invalid value."""


class SweepError(CpgMjError, RuntimeError):
    """A sweep cannot run (no scheduler, no workers, folder in use)."""


# ------------------------------------------------------------------------- parameters
@dataclasses.dataclass(frozen=True)
class Param:
    """A sweepable parameter: ``owner`` is sim, eval, cpg, mapping or weights."""

    key: str
    owner: str
    field: str
    numeric: bool
    sequence: bool


def parameters() -> dict[str, Param]:
    """Every parameter a grid file may set, by its key (see the module docstring)."""
    from .evaluate import EvalConfig
    from .legs import LegMapping
    from .params import CPGParams
    from .scoring import Weights
    from .sim import SimConfig

    def kind(f):
        d = f.default
        typ = str(f.type)
        numeric = (isinstance(d, (int, float)) and not isinstance(d, bool)) or (d is None and "float" in typ)
        return numeric, isinstance(d, tuple)

    out = {}
    for owner, cls, prefix, skip in (("sim", SimConfig, "", {"mapping", "cpg"}),
                                     ("eval", EvalConfig, "", {"sim", "weights", "video", "nthread"}),
                                     ("cpg", CPGParams, "cpg.", set()),
                                     ("mapping", LegMapping, "mapping.", set()),
                                     ("weights", Weights, "weights.", set())):
        for f in dataclasses.fields(cls):
            if f.name in skip:
                continue
            numeric, seq = kind(f)
            key = prefix + f.name
            out[key] = Param(key, owner, f.name, numeric, seq)
    return out


# ------------------------------------------------------------------------- the grid
@dataclasses.dataclass(frozen=True)
class Point:
    """One grid point: its swept values, resolved configuration and hash."""

    index: int
    values: dict[str, Any]
    config: Any  # EvalConfig
    config_json: dict
    hash: str


@dataclasses.dataclass(frozen=True)
class Grid:
    """A validated grid: fixed settings, swept lists (file order) and every point."""

    path: Path
    text: str
    fixed: dict[str, Any]
    swept: dict[str, list]
    points: tuple[Point, ...]


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _flatten(table: dict, prefix: str, where: str, out: dict) -> dict:
    for k, v in table.items():
        key = prefix + k
        if isinstance(v, dict):
            _flatten(v, key + ".", where, out)
        elif key in out:
            raise GridError(f"{where}: parameter {key!r} is given twice")
        else:
            out[key] = v
    return out


def _scalar_ok(v, depth=0) -> bool:
    if isinstance(v, (bool, int, float, str)):
        return True
    return isinstance(v, list) and depth < 3 and all(_scalar_ok(x, depth + 1) for x in v)


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _check_value(params: dict[str, Param], key: str, v, where: str) -> None:
    """Type checks the dataclasses do not make (CPGParams accepts numeric strings)."""
    p = params[key]
    if not _scalar_ok(v):
        raise GridError(f"{where} {key} has an unsupported value {v!r} (use numbers, strings or lists)")
    if p.numeric and isinstance(v, str):
        raise GridError(f"{where} {key} must be a number, got {v!r}")
    if isinstance(v, list) and not p.sequence:
        raise GridError(f"{where} {key} must be a single value, got the list {_fmt(v)}")


def _unknown(params: dict[str, Param], key: str, where: str) -> GridError:
    near = difflib.get_close_matches(key, list(params), n=1, cutoff=0.6)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    groups = {}
    for k in params:
        head, _, tail = k.rpartition(".")
        groups.setdefault(head, []).append(tail)
    known = "; ".join(", ".join(v) if not h else f"{h}.{{{', '.join(v)}}}" for h, v in groups.items())
    return GridError(f"{where} unknown parameter {key!r}{hint}; known: {known}")


def resolve(settings: dict[str, Any], params: dict[str, Param] | None = None):
    """The :class:`~cpg_mj.evaluate.EvalConfig` of one point's settings (validated)."""
    from .evaluate import EvalConfig
    from .legs import LegMapping
    from .params import CPGParams
    from .robots import get_robot
    from .scoring import Weights
    from .sim import SimConfig

    params = params or parameters()
    groups: dict[str, dict] = {"sim": {}, "eval": {}, "cpg": {}, "mapping": {}, "weights": {}}
    for key, v in settings.items():
        p = params[key]
        groups[p.owner][p.field] = _tuples(v)
    robot = get_robot(groups["sim"].pop("robot", SimConfig.robot))
    cpg = CPGParams(**groups["cpg"])
    base = robot.mapping if robot.mapping is not None else LegMapping()
    mapping = dataclasses.replace(base, **groups["mapping"])
    weights = Weights(**groups["weights"])
    sim = SimConfig(robot=robot.name, mapping=mapping, cpg=cpg, **groups["sim"])
    return EvalConfig(sim=sim, weights=weights, video=False, nthread=0, **groups["eval"])


def config_json(cfg) -> dict:
    """The resolved configuration that identifies a point (no video / thread settings)."""
    d = json_safe(dataclasses.asdict(cfg))
    d.pop("video", None)
    d.pop("nthread", None)
    return d


_ENV_CACHE: dict[str, dict] = {}


def environment(robot: str) -> dict:
    """What else a point's results depend on: versions and the robot's model files."""
    if robot not in _ENV_CACHE:
        import mujoco

        from .report import model_hashes

        files = model_hashes(robot)
        _ENV_CACHE[robot] = {"cpg_mj": __version__, "mujoco": mujoco.__version__, "model_files": files}
    return _ENV_CACHE[robot]


def point_hash(cfg_json: dict, env: dict) -> str:
    """SHA-256 (first :data:`HASH_LEN` hex digits) of a point's configuration and environment."""
    import hashlib

    text = json.dumps({"config": cfg_json, "env": env}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_LEN]


def parse_grid(data: dict, where: str = "grid", path: Path | None = None, text: str = "") -> Grid:
    """Validate a parsed grid file and resolve every point (see the module docstring)."""
    params = parameters()
    for k, v in data.items():
        if k not in ("fixed", "sweep"):
            raise GridError(f"{where}: unknown table or key {k!r} (a grid file has [fixed] and [sweep])")
        if not isinstance(v, dict):
            raise GridError(f"{where}: {k} must be a table ([{k}]), got {v!r}")
    fixed = _flatten(data.get("fixed", {}), "", where, {})
    swept = _flatten(data.get("sweep", {}), "", where, {})
    for key, v in fixed.items():
        if key not in params:
            raise _unknown(params, key, f"{where}: [fixed]")
        _check_value(params, key, v, f"{where}: [fixed]")
    if not swept:
        raise GridError(f"{where}: [sweep] holds no parameter; give at least one list of values")
    for key, vs in swept.items():
        if key not in params:
            raise _unknown(params, key, f"{where}: [sweep]")
        if key in fixed:
            raise GridError(f"{where}: {key} is both in [fixed] and in [sweep]")
        if not isinstance(vs, list):
            raise GridError(f"{where}: [sweep] {key} must be a list of values, got {vs!r}")
        if not vs:
            raise GridError(f"{where}: [sweep] {key} is an empty list")
        seen = set()
        for v in vs:
            _check_value(params, key, v, f"{where}: [sweep]")
            tag = json.dumps(v)
            if tag in seen:
                raise GridError(f"{where}: [sweep] {key} repeats the value {_fmt(v)}")
            seen.add(tag)
    keys = list(swept)
    points, hashes, planned = [], {}, set()
    combos = list(itertools.product(*swept.values()))
    for i, combo in enumerate(combos):
        values = dict(zip(keys, combo))
        ctx = ", ".join(f"{k} = {_fmt(v)}" for k, v in values.items())
        try:
            cfg = resolve({**fixed, **values}, params)
            cfg.sim.network_params()  # the per-point check the simulation makes (RK4 steps)
            plan_key = (cfg.sim.robot, cfg.sim.control_hz)
            if plan_key not in planned:  # what only the simulation's planning checks
                _check_plan(cfg)
                planned.add(plan_key)
        except CpgMjError as e:
            msg = " ".join(str(e).split())
            raise GridError(f"{where}: point {i + 1} of {len(combos)} ({ctx}): {msg}") from None
        cj = config_json(cfg)
        h = point_hash(cj, environment(cfg.sim.robot))
        if h in hashes:
            raise GridError(f"{where}: points {hashes[h] + 1} and {i + 1} resolve to the same configuration ({ctx})")
        hashes[h] = i
        points.append(Point(i, values, cfg, cj, h))
    return Grid(path or Path(where), text, fixed, swept, tuple(points))


def _check_plan(cfg) -> None:
    from .sim import check_run

    check_run(cfg.sim)


def load_grid(path: str | os.PathLike) -> Grid:
    """Read and validate a grid file; raises :class:`GridError` (one line) if it is bad."""
    p = Path(path)
    where = f"grid file {p}"
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise GridError(f"{where}: cannot read it ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError:
        raise GridError(f"{where}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise GridError(f"{where}: invalid TOML: {' '.join(str(e).split())}") from None
    return parse_grid(data, where, p, text)


# ------------------------------------------------------------------------- the work
def _run_point(cfg, nthread: int, robot=None) -> dict:
    """One task: evaluate one grid point (all modes x seeds in one batch).

    ``robot``: the point's :class:`~cpg_mj.robots.RobotSpec` (with its compiled model),
    sent along so that a worker needs no copy of a description file or its model."""
    import socket

    from .evaluate import run_evaluation

    if robot is not None:
        from .describe import register

        register(robot)

    t0 = time.time()
    res = run_evaluation(dataclasses.replace(cfg, nthread=nthread), progress=False)
    return {"rows": json_safe(res.rows), "selected": res.selection.mode, "why": res.selection.why,
            "pareto": list(res.pareto), "wall_s": time.time() - t0,
            "worker": f"{socket.gethostname()}:{os.getpid()}", "nthread": nthread}


def _decode(v, key=""):
    """Inverse of json_safe's non-finite strings (names and reasons stay strings)."""
    if isinstance(v, dict):
        return {k: _decode(x, k) for k, x in v.items()}
    if isinstance(v, list):
        return v if key in ("fall_reasons",) else [_decode(x, key) for x in v]
    if isinstance(v, str) and key not in ("name", "fall_reasons") and v in _NON_FINITE:
        return _NON_FINITE[v]
    return v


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


def _clean_temp(folder: Path) -> int:
    n = 0
    if folder.is_dir():
        for p in folder.iterdir():
            if p.is_file() and p.name.startswith(".") and ".tmp" in p.name:
                p.unlink(missing_ok=True)
                n += 1
    return n


class _Lock:
    def __init__(self, folder: Path):
        self.path = folder / LOCK
        self.f = None

    def __enter__(self):
        import fcntl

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


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


def _connect(scheduler: str | None, workers: int | None, pending: int, log):
    """A (client, cluster, description) triple; the cluster is None for an external scheduler."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SweepError(f"cannot connect to the scheduler at {scheduler}: {' '.join(str(e).split())}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError):
            client.close()
            raise SweepError(f"the scheduler at {scheduler} has no workers (waited 60 s)") from None
        return client, None, f"scheduler {scheduler}"
    n = min(workers or _cores(), max(pending, 1))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    return client, cluster, f"a local cluster of {n} worker process{'es' if n != 1 else ''}"


def _task_threads(client) -> int:
    ws = client.scheduler_info().get("workers", {}).values()
    several = len(ws) > 1 or any(w.get("nthreads", 1) > 1 for w in ws)
    return 1 if several else 0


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


def default_out(grid_path: str | os.PathLike) -> Path:
    return Path("results") / f"sweep-{Path(grid_path).stem}"


def run_sweep(grid: Grid, out: str | os.PathLike | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True) -> SweepResult:
    """Evaluate every point not finished yet, then write the table, summary and heat map."""
    from .evaluate import Progress

    t0 = time.time()
    out = io.ensure_dir(default_out(grid.path) if out is None else out)

    def log(msg):
        if progress:
            print(msg, file=sys.stderr, flush=True)

    with _Lock(out):
        points_dir = io.ensure_dir(out / POINTS)
        _clean_temp(out)
        _clean_temp(points_dir)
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
        head = (f"sweep: {len(grid.points)} points x 8 modes x {'/'.join(map(str, seeds))} seed(s); "
                f"{skipped} finished before, {len(pending)} to run")
        if pending:
            client, cluster, where = _connect(scheduler, workers, len(pending), log)
            try:
                nthread = _task_threads(client)
                log(f"{head} on {where} (batch threads per task: {nthread or 'all cores'})")
                _compute(client, pending, nthread, points_dir, records,
                         Progress(f"sweep {len(pending)} points", progress))
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        else:
            log(head)
        rows, columns = build_table(grid, records)
        files = write_table(out, rows, columns)
        summary, text = summarize(grid, rows)
        files["summary.txt"] = io.write_text(out / "summary.txt", text + "\n")
        files["summary.json"] = io.write_json(out / "summary.json", summary)
        files[HEATMAP] = heatmap(grid, rows, out / HEATMAP)
        wall = time.time() - t0
        manifest.update(status="complete", computed=len(pending), skipped=skipped, wall_seconds=wall,
                        files=sorted(str(Path(f).relative_to(out)) for f in files.values()))
        io.write_json(out / "sweep.json", manifest)
    return SweepResult(out, grid, records, rows, columns, summary, text, len(pending), skipped, wall, files)


def _compute(client, pending, nthread, points_dir, records, bar) -> None:
    import uuid

    from distributed import as_completed

    from .robots import get_robot

    token = uuid.uuid4().hex[:8]
    futures = {}
    specs = {}  # each robot's spec (and compiled model) is sent to the workers once
    for p in pending:
        name = p.config.sim.robot
        if name not in specs:
            spec = get_robot(name)
            specs[name] = client.scatter(spec, broadcast=True) if spec.compiled is not None else None
        f = client.submit(_run_point, p.config, nthread, specs[name], key=f"cpg-mj-point-{p.hash}-{token}",
                          pure=False)
        futures[f] = p
    done = 0
    bar(0, len(pending))
    try:
        for fut in as_completed(futures):
            p = futures[fut]
            res = fut.result()
            rec = {"hash": p.hash, "params": p.values, "config": p.config_json,
                   "env": environment(p.config.sim.robot), "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                   **res}
            io.write_json(points_dir / f"{p.hash}.json", json_safe(rec))
            records[p.hash] = json.loads(json.dumps(json_safe(rec)))
            fut.release()
            done += 1
            bar(done, len(pending))
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def _manifest(grid: Grid, status: str, scheduler) -> dict:
    from .report import versions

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


# ------------------------------------------------------------------------- the table
_LEAD = ("point", "mode", "rank", "winner")


def build_table(grid: Grid, records: dict[str, dict]) -> tuple[list[dict], list[str]]:
    """One row per (point, mode), in grid order and, within a point, evaluate's ranking."""
    rows, columns = [], None
    for p in grid.points:
        rec = records[p.hash]
        for rank, mr in enumerate(rec["rows"], 1):
            mr = _decode(mr)
            row = dict(p.values)
            row.update(point=p.hash, mode=mr["name"], rank=rank, winner=mr["name"] == rec["selected"])
            for k, v in mr.items():
                if k in ("name", "weights"):
                    continue
                if k == "spread":
                    row.update({f"spread.{s}": x for s, x in v.items()})
                else:
                    row[k] = v
            rows.append(row)
            if columns is None:
                columns = list(row)
    return rows, columns or list(grid.swept) + list(_LEAD)


def _csv_value(v):
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if v is None:
        return ""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(json_safe(v))
    return v


def write_table(out: Path, rows: list[dict], columns: list[str]) -> dict[str, Path]:
    """``results.csv`` and ``results.jsonl`` (atomically)."""
    import csv
    import io as _io

    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_csv_value(r.get(c)) for c in columns])
    lines = "".join(json.dumps(json_safe({c: r.get(c) for c in columns}), allow_nan=False) + "\n" for r in rows)
    return {TABLE_CSV: io.write_text(out / TABLE_CSV, buf.getvalue()),
            TABLE_JSONL: io.write_text(out / TABLE_JSONL, lines)}


# ------------------------------------------------------------------------- summary
def _mode_order(rows) -> list[str]:
    from .modes import PAPER_MODES

    names = [m.name for m in PAPER_MODES]
    extra = [m for m in dict.fromkeys(r["mode"] for r in rows) if m not in names]
    return names + extra


def _winners(grid: Grid, rows: list[dict]) -> dict[str, dict]:
    """Per point hash: its winning row."""
    return {r["point"]: r for r in rows if r["winner"]}


def _majority(hashes: list[str], win: dict[str, dict], score: dict[tuple[str, str], float], order):
    """The most frequent winner over some points; ties by mean score there, then mode order."""
    counts: dict[str, int] = {}
    for h in hashes:
        counts[win[h]["mode"]] = counts.get(win[h]["mode"], 0) + 1

    def key(m):
        s = [score[(h, m)] for h in hashes if (h, m) in score]
        return (-counts[m], -(sum(s) / len(s)) if s else 0.0, order.index(m))

    best = min(counts, key=key)
    return best, counts[best], counts


def summarize(grid: Grid, rows: list[dict]) -> tuple[dict, str]:
    """Which mode wins where: counts, per-mode regions, a table over the first two swept
    parameters (majority over the others) and per-parameter majorities."""
    order = _mode_order(rows)
    win = _winners(grid, rows)
    score = {(r["point"], r["mode"]): r["score"] for r in rows}
    keys = list(grid.swept)
    n = len(grid.points)
    counts = {m: sum(w["mode"] == m for w in win.values()) for m in order}
    counts = {m: c for m, c in sorted(counts.items(), key=lambda kv: (-kv[1], order.index(kv[0]))) if c}
    fixed = grid.points[0].config
    lines = [f"sweep of {n} points ({' x '.join(f'{k} ({len(v)})' for k, v in grid.swept.items())}); "
             f"robot {fixed.sim.robot}" + (f", {fixed.sim.seconds:g} s, {fixed.seeds} seed(s)"
                                          if "seconds" not in keys and "seeds" not in keys else ""),
             "winners: " + ", ".join(f"{m} {c}/{n}" for m, c in counts.items())]
    fell = [h for h, w in win.items() if not w["upright"]]
    if fell:
        lines.append(f"at {len(fell)} of {n} points no mode stayed upright in every seed")
    regions = {}
    lines.append("where each mode wins:")
    for m in counts:
        hs = [p for p in grid.points if win[p.hash]["mode"] == m]
        reg = {k: [v for v in grid.swept[k] if any(p.values[k] == v for p in hs)] for k in keys}
        regions[m] = reg
        desc = "; ".join(f"{k} in {{{', '.join(_fmt(v) for v in vs)}}}" for k, vs in reg.items())
        best = max(hs, key=lambda p: win[p.hash]["score"])
        lines.append(f"  {m:8s} {len(hs):3d} point(s): {desc}; best score {win[best.hash]['score']:.3f} at "
                     + ", ".join(f"{k} = {_fmt(v)}" for k, v in best.values.items()))
    cells = _cells(grid, win, score, order)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    others = keys[2:]
    title = f"winning mode by {x}" + (f" (rows) and {y} (columns)" if y else "")
    if others:
        title += f", majority over {', '.join(others)}"
    lines.append(title + ":")
    yvals = grid.swept[y] if y else [None]
    width = max(8, *(len(_fmt(v)) + 1 for v in yvals if v is not None), *(len(m) + 6 for m in order))
    lines.append(" " * 14 + "".join(f"{_fmt(v) if v is not None else '':>{width}s}" for v in yvals))
    for xv in grid.swept[x]:
        cellt = []
        for yv in yvals:
            c = cells[(json.dumps(xv), json.dumps(yv))]
            cellt.append(c["mode"] + (f" {c['count']}/{c['n']}" if c["n"] > 1 else ""))
        lines.append(f"  {_fmt(xv):>12s}" + "".join(f"{t:>{width}s}" for t in cellt))
    by_param = {}
    if len(keys) > 1:
        lines.append("majority winner per parameter value:")
        for k in keys:
            parts = []
            for v in grid.swept[k]:
                hs = [p.hash for p in grid.points if p.values[k] == v]
                best, c, _ = _majority(hs, win, score, order)
                by_param.setdefault(k, []).append({"value": v, "mode": best, "count": c, "n": len(hs)})
                parts.append(f"{_fmt(v)}: {best} {c}/{len(hs)}")
            lines.append(f"  {k}: " + ", ".join(parts))
    summary = {
        "points": n, "swept": keys, "counts": counts, "regions": regions,
        "winners": [{"point": p.hash, **p.values, "mode": win[p.hash]["mode"], "score": win[p.hash]["score"],
                     "upright": win[p.hash]["upright"]} for p in grid.points],
        "heatmap": {"x": x, "y": y, "aggregated_over": others,
                    "cells": [{x: json.loads(a), **({y: json.loads(b)} if y else {}), **c}
                              for (a, b), c in cells.items()]},
        "by_param": by_param,
    }
    return summary, "\n".join(lines)


def _cells(grid: Grid, win, score, order) -> dict:
    keys = list(grid.swept)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    cells = {}
    for xv in grid.swept[x]:
        for yv in (grid.swept[y] if y else [None]):
            hs = [p.hash for p in grid.points if p.values[x] == xv and (y is None or p.values[y] == yv)]
            best, c, counts = _majority(hs, win, score, order)
            sc = [score[(h, best)] for h in hs]
            cell = {"mode": best, "count": c, "n": len(hs), "score": sum(sc) / len(sc), "counts": counts}
            if len(hs) == 1:
                others = sorted((s for (h, m), s in score.items() if h == hs[0] and m != best), reverse=True)
                cell["margin"] = cell["score"] - others[0] if others else None
            cells[(json.dumps(xv), json.dumps(yv))] = cell
    return cells


def heatmap(grid: Grid, rows: list[dict], path: Path) -> Path:
    """A heat map of the winning mode over the first two swept parameters (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    order = _mode_order(rows)
    win = _winners(grid, rows)
    score = {(r["point"], r["mode"]): r["score"] for r in rows}
    cells = _cells(grid, win, score, order)
    keys = list(grid.swept)
    x, y = keys[0], (keys[1] if len(keys) > 1 else None)
    xs = grid.swept[x]
    ys = grid.swept[y] if y else [None]
    palette = list(plt.get_cmap("tab10").colors)
    colors = [palette[i % len(palette)] for i in range(len(order))]
    idx = np.zeros((len(ys), len(xs)), dtype=int)
    fig, ax = plt.subplots(figsize=(max(6.5, 1.5 * len(xs) + 2.5), max(3.5, 0.9 * len(ys) + 2.4)))
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            idx[j, i] = order.index(cells[(json.dumps(xv), json.dumps(yv))]["mode"])
    ax.imshow(idx, cmap=ListedColormap(colors), vmin=-0.5, vmax=len(order) - 0.5, origin="lower", aspect="auto")
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            c = cells[(json.dumps(xv), json.dumps(yv))]
            if c["n"] > 1:
                sub = f"{c['count']}/{c['n']} points"
            else:
                sub = f"{c['score']:.3f}" + (f" (+{c['margin']:.3f})" if c.get("margin") is not None else "")
            fell = not all(win[h]["upright"] for h in [p.hash for p in grid.points if p.values[x] == xv
                                                       and (y is None or p.values[y] == yv)])
            ax.text(i, j, f"{c['mode']}\n{sub}" + (" (fell)" if fell else ""), ha="center", va="center",
                    fontsize=9, color="black")
    ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs])
    ax.set_xlabel(x)
    if y:
        ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
        ax.set_ylabel(y)
    else:
        ax.set_yticks([])
    others = keys[2:]
    cfg = grid.points[0].config
    title = f"winning mode over {x}" + (f" x {y}" if y else "")
    sub = f"robot {cfg.sim.robot}; {len(grid.points)} points; cell text: winner and "
    if others:
        n_other = len(grid.points) // (len(xs) * len(ys))
        title += (f"\nmajority over the other swept parameters ({n_other} points per cell): "
                  f"{', '.join(others)}")
        sub += "points it wins"
    else:
        sub += "its score (+ lead over the runner-up)"
    import textwrap

    width = max(70, int(fig.get_figwidth() * 14))
    ax.set_title("\n".join(textwrap.fill(t, width) for t in (title + "\n" + sub).split("\n")), fontsize=10)
    used = [m for m in order if any(c["mode"] == m for c in cells.values())]
    ax.legend(handles=[Patch(color=colors[order.index(m)], label=m) for m in used], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), fontsize=9, title="mode")
    fig.tight_layout()
    with io.atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------------- CLI
def add_parser(subparsers) -> None:
    """Register ``cpg-mj sweep`` on the CLI's subparsers."""
    from .cli import int_at_least

    sw = subparsers.add_parser("sweep", help="evaluate all 8 modes over a parameter grid (Dask); which mode wins where")
    sw.add_argument("--grid", type=Path, required=True, help="grid file (TOML: [fixed] and [sweep] tables)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)")
    sw.add_argument("--out", type=Path, default=None, help="output folder (default results/sweep-<grid stem>)")
    sw.add_argument("--workers", type=int_at_least("--workers", 1), default=None,
                    help="local cluster worker processes (default: one per core)")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    sw.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    """``cpg-mj sweep``: validate the grid (before any work), run it, print the summary."""
    import logging

    if args.scheduler and args.workers:
        raise SweepError("--workers sizes the local cluster; with --scheduler the scheduler's workers are used")
    grid = load_grid(args.grid)
    out = default_out(args.grid) if args.out is None else args.out
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, expected a folder")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SweepError('cpg-mj sweep needs Dask distributed: pip install "cpg-mj[sweep]"') from None
    logging.getLogger("distributed").setLevel(logging.ERROR)
    res = run_sweep(grid, out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    print(res.summary_text)
    print(f"{res.computed} point(s) computed, {res.skipped} reused, {res.wall_s:.1f} s; wrote {res.out}/"
          f"{TABLE_CSV}, {TABLE_JSONL}, summary.txt, {HEATMAP}")
    return 0
