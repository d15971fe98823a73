"""The course drive as tasks (cpg_mj.studies.drive.drive_task): one per controller, the same
results bit for bit as one batch here; on a real local cluster from the command line, and
resumed after a kill."""

import dataclasses
import json
import pickle

import numpy as np
import pytest
from cli_helpers import run

import cpg_mj
from cpg_mj.cli import commands
from cpg_mj.scale.cluster import TASKS
from cpg_mj.studies import drive, drive_report

COURSE = """name = "tiny"

[[segment]]
duration_s = 3.0
speed_mps = 0.15

[[segment.push]]
at_s = 2.5
direction = "+y"
dv_mps = 0.3

[[segment]]
length_m = 1.0
speed_mps = 0.5
slope_deg = 4.0
"""
"""A short course with a clock segment, a push, an odometer segment on a slope and a
speed step (the threshold baseline switches on it)."""

MODES = ("walk", "trot", "gallop")


def _same_recordings(a, b) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert set(ra) == set(rb)
        for k in ra:
            x, y = ra[k], rb[k]
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y, equal_nan=True), k
            else:
                assert x == y or (x != x and y != y), k


def test_a_drive_as_one_task_per_controller_equals_one_batch_bit_for_bit(tmp_path, monkeypatch):
    """Each task gets only picklable objects (unpickled here as a worker would, in another
    folder where the relative course path means nothing) and the nthread argument last,
    as TaskMapper passes it; the assembled drive equals the one batch here exactly."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(COURSE)
    dc = cpg_mj.DriveConfig(course="tiny.toml", seeds=2, modes=MODES)
    here = drive.drive(dc)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    seen, ticks = [], []

    def map_tasks(fn, arg_list):
        assert fn is drive.drive_task  # a module-level function: Dask pickles it by name
        seen.append([(a[3].name, list(a[4])) for a in arg_list])
        monkeypatch.chdir(elsewhere)
        try:
            return [pickle.loads(pickle.dumps(fn(*pickle.loads(pickle.dumps(a)), 1))) for a in arg_list]
        finally:
            monkeypatch.chdir(tmp_path)

    there = drive.drive(dc, map_tasks=map_tasks, progress=lambda done, total: ticks.append((done, total)))
    names = ["selector", "fixed walk", "fixed trot", "fixed gallop", "threshold walk/trot/gallop"]
    assert seen == [[(n, [0, 1]) for n in names]]  # one task per controller, all its seeds in it
    assert ticks == [(5, 5)]  # a plain map_tasks: the tasks finished, at its end
    assert there["jobs"] == here["jobs"] == [(n, s) for n in names for s in (0, 1)]
    assert there["metrics"] == here["metrics"]
    assert any(r["switches"] for r in here["metrics"])  # the threshold baseline switched on the step
    _same_recordings(here["recordings"], there["recordings"])
    for f in dataclasses.fields(drive.Log):
        a, b = getattr(here["log"], f.name), getattr(there["log"], f.name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
    assert there["settings"] == here["settings"] and there["names"] == here["names"]


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_drive_on_a_local_cluster_resumes_after_a_kill_and_writes_the_numbers_of_a_run_here(
        tmp_path, capsys, monkeypatch):
    """Killed after its tasks, before its files: started again into the same folder, the
    tasks still kept are reused and the rest run; drive.json and the arrays are those of a
    drive run here without a cluster, and the progress bar counted tasks."""
    (tmp_path / "tiny.toml").write_text(COURSE)
    argv = ["drive", "--course", tmp_path / "tiny.toml", "--seeds", "1", "--modes", ",".join(MODES),
            "--no-video", "--quiet"]
    out = tmp_path / "cluster"

    def killed(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(drive_report, "write_drive", killed)
    rc, _, _ = run(capsys, *argv, "--workers", "2", "--out", out)
    kept = sorted((out / TASKS).glob("*.pkl"))
    assert rc == 130 and len(kept) == 5  # one task per controller
    assert json.loads((out / "manifest.json").read_text())["kind"] == "drive"
    monkeypatch.undo()
    for f in kept[:2]:  # as if killed while these two were running
        f.unlink()
    ticks = []

    class Bar:
        def __init__(self, label, enabled=True, unit="step"):
            self.unit = unit

        def __call__(self, done, total):
            ticks.append((done, total, self.unit))

        def close(self):
            pass

    monkeypatch.setattr(commands, "Progress", Bar)
    rc, _, err = run(capsys, *argv[:-1], "--workers", "2", "--out", out)
    assert rc == 0 and "resumed: 3 finished tasks reused, 2 run" in err, err
    assert ticks == [(3, 5, "task"), (4, 5, "task"), (5, 5, "task")]
    assert not (out / TASKS).exists()
    rc, _, _ = run(capsys, *argv, "--out", tmp_path / "here")
    assert rc == 0
    doc, ref = (json.loads((d / "drive.json").read_text()) for d in (out, tmp_path / "here"))
    assert doc == ref  # every number, bit for bit (same settings, versions and commit too)
    for name in ["decisions.npz", *(f"recordings/{f.name}" for f in (tmp_path / "here" / "recordings").iterdir())]:
        with np.load(out / name) as a, np.load(tmp_path / "here" / name) as b:
            assert set(a.files) == set(b.files), name
            for k in a.files:
                assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), (name, k)
