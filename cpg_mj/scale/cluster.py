"""Dask clusters for every study: connect, run tasks, keep each finished task's result.

A study that can run on many machines takes a ``map_tasks(fn, argument tuples) ->
results`` (in order): the scenario suite (one task per scenario and mode), transitions
(one per batch of runs), tune (one per population), the drive (one per controller). :func:`task_mapper` gives one that
runs each call as a Dask task, on the scheduler at an address or on a local cluster of
single-thread worker processes. Workers receive the task's arguments (configurations
carrying their robot spec and model), never names or paths, so they may start in any
directory or on any machine.

With a ``store`` folder every finished task's result is written there as it finishes
(``<store>/.tasks/<key>.pkl``, atomically): a study killed midway and started again
with the same configuration into the same folder runs only the tasks that had not
finished. A task's key is the study's configuration hash, the number of the call and the
task's place in it, so a different configuration never reuses a result.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import pickle
import shutil
import signal
import threading
import time
from pathlib import Path

from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

TASKS = ".tasks"
"""The hidden folder of finished tasks' results inside a study's output folder."""


class ClusterError(CpgMjError, RuntimeError):
    """A cluster that cannot be reached or used."""


def dask_setup(worker) -> None:
    """Run in each local worker process as it starts (a Dask preload): ignore SIGINT, so
    that Ctrl-C on the terminal's process group reaches only the study's own process."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def quietly_close(client, cluster) -> None:
    """Close a client and its local cluster without the shutdown noise of distributed."""
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    with contextlib.suppress(Exception):
        client.close()
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close()


def cores() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


def connect(scheduler: str | None, workers: int | None, pending: int, log):
    """A (client, cluster, description) triple; the cluster is None for an external scheduler."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError('running on a cluster needs Dask distributed: pip install "cpg-mj[sweep]"') from None

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise ClusterError(f"cannot connect to the scheduler at {scheduler}: {' '.join(str(e).split())}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError):
            client.close()
            raise ClusterError(f"the scheduler at {scheduler} has no workers (waited 60 s)") from None
        return client, None, f"scheduler {scheduler}"
    n = min(workers or cores(), max(pending, 1))
    # The workers are processes of ours: what they fail at reaches the client as a task's
    # error. Their own log would add only shutdown races (a heartbeat to a scheduler that
    # has just closed, with its traceback) to a command's one-line output.
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard": False}, preload=[__name__],
                           silence_logs=logging.CRITICAL)
    client = Client(cluster)
    return client, cluster, f"a local cluster of {n} worker process{'es' if n != 1 else ''}"


def task_threads(client) -> int:
    """Threads each task's batch may use: 1 when the cluster has more than one worker
    thread (they share the machine), else 0 (all cores)."""
    ws = client.scheduler_info().get("workers", {}).values()
    several = len(ws) > 1 or any(w.get("nthreads", 1) > 1 for w in ws)
    return 1 if several else 0


def timed(fn, *args):
    """``(fn(*args), seconds it took)``: what a worker returns, so the busy share is known."""
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


class TaskMapper:
    """``map_tasks`` over a Dask client (see the module docstring).

    Attributes:
        calls: number of ``map_tasks`` calls so far.
        tasks: tasks submitted; ``reused``: results read back from the store instead.
        busy_s: seconds the workers spent in tasks (sum over tasks).
    """

    def __init__(self, client, nthread: int, store: Path | None = None, key: str = ""):
        self.client, self.nthread, self.key = client, nthread, key
        self.store = None if store is None else Path(store) / TASKS
        self.calls = self.tasks = self.reused = 0
        self.busy_s = 0.0

    def _path(self, call: int, i: int) -> Path | None:
        if self.store is None:
            return None
        h = hashlib.sha256(f"{self.key}|{call}|{i}".encode()).hexdigest()[:24]
        return self.store / f"{h}.pkl"

    def _load(self, path: Path | None):
        if path is None or not path.is_file():
            return None
        try:
            with open(path, "rb") as f:
                return pickle.load(f)
        except Exception:  # noqa: BLE001 - a torn or foreign file is recomputed, never trusted
            return None

    takes_progress = True
    """:meth:`__call__` takes ``progress``: a study may count finished tasks with it."""

    def __call__(self, fn, arg_list, progress=None):
        """``[fn(*args, nthread) for args in arg_list]``, as tasks; ``progress(finished,
        tasks)``, when given, after the reused results are read and as each task finishes."""
        from distributed import as_completed

        call = self.calls
        self.calls += 1
        arg_list = list(arg_list)
        out = [None] * len(arg_list)
        todo = {}
        for i, args in enumerate(arg_list):
            got = self._load(self._path(call, i))
            if got is not None:
                out[i] = got
                self.reused += 1
            else:
                todo[self.client.submit(timed, fn, *args, self.nthread, pure=False)] = i
        if todo and self.store is not None:
            io.ensure_dir(self.store)
        done = len(arg_list) - len(todo)
        if progress is not None:
            progress(done, len(arg_list))
        for fut in as_completed(list(todo)):
            res, seconds = fut.result()
            i = todo[fut]
            out[i] = res
            self.tasks += 1
            self.busy_s += seconds
            path = self._path(call, i)
            if path is not None:
                with io.atomic_path(path) as tmp:
                    tmp.write_bytes(pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL))
            done += 1
            if progress is not None:
                progress(done, len(arg_list))
        return out

    def forget(self) -> None:
        """Remove the store of finished tasks (the study's files are written)."""
        if self.store is not None and self.store.is_dir():
            for f in self.store.glob("*.pkl"):
                f.unlink(missing_ok=True)
            shutil.rmtree(self.store, ignore_errors=True)


@contextlib.contextmanager
def task_mapper(scheduler: str | None, workers: int | None, log=lambda m: None, store=None, key: str = "",
                nthread: int | None = None):
    """A :class:`TaskMapper` on the scheduler at ``scheduler``, or on a local cluster of
    ``workers`` single-thread processes; closed on exit. ``store`` and ``key``: keep each
    finished task's result (see the module docstring). ``nthread``: the threads of each
    task's batch (default :func:`task_threads`; the scaling measurement gives 1, so that
    one worker is one core)."""
    client, cluster, desc = connect(scheduler, workers, workers or cores(), log)
    log(f"running on {desc}")
    try:
        yield TaskMapper(client, task_threads(client) if nthread is None else nthread, store, key)
    finally:
        quietly_close(client, cluster)
