"""Reliability: each way the tool once broke, as a test.

Every test here failed on the code before the fix. Commands run in-process through
``cpg_mj.cli.main`` where they can (fast, capsys), in a subprocess where the test is about
the process itself (signals, hangs, tracebacks printed by other processes).
"""

import hashlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import pytest
from cli_helpers import one_line_error, run

from cpg_mj.network.constraints import enumerate_modes, load_constraints
from cpg_mj.scale.sweep import GridError, parse_grid
from cpg_mj.studies import report
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

TWO_MODES = ["--set", 'modes=["walk", "trot"]']
"""Two modes instead of the paper's 8: these tests are about run folders, files and
messages, which every mode gets the same way (the 8-mode contract: tests/test_evaluate.py)."""
SHORT = ["--seconds", "3", "--seeds", "1", "--no-video", "--quiet", *TWO_MODES]


def cli(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "cpg_mj", *map(str, args)], check=False, capture_output=True,
                          text=True, timeout=timeout, **kw)


def snapshot(folder: Path) -> dict:
    """Every file under ``folder``: relative path -> (bytes hash, mtime_ns)."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


FOREIGN = {".settings.tmpl": "x", ".notes.tmp.bak": "y", ".notes.tmp": "z", "notes.txt": "mine",
           ".mine.json.abcdefgh.tmp": "not a temporary of ours", ".grid.toml.txt": "w"}


def put_foreign(folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in FOREIGN.items():
        (folder / name).write_text(text)
    return {n: v for n, v in snapshot(folder).items() if n in FOREIGN}


def assert_foreign_untouched(folder: Path, before: dict) -> None:
    now = snapshot(folder)
    for name, state in before.items():
        assert now.get(name) == state, f"{name} was deleted or changed"


# ---------------------------------------------------------------- 1, 8: sweep clean-up and failed points
GRID_WITH_FAILING_POINT = """
[fixed]
seconds = 3.0
seeds = 1
[sweep]
cpg.k = [1.0, 1000.0]
"""


@pytest.fixture(scope="module")
def failing_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep13")
    grid = d / "g.toml"
    grid.write_text(GRID_WITH_FAILING_POINT)
    out = d / "out"
    out.mkdir()
    (out / "sweep.json").write_text("{}")  # a sweep folder of an earlier run
    before = put_foreign(out)
    (out / "points").mkdir()
    before_points = put_foreign(out / "points")
    # what a killed sweep leaves: temporaries of its own files, which it may remove
    (out / ".results.csv.k2j4h6g8.tmp").write_text("partial")
    (out / "points" / ".0123456789abcdef.json.abcdefgh.tmp").write_text("partial")
    res = cli("sweep", "--grid", grid, "--out", out, "--workers", "1", "--quiet")
    return out, res, before, before_points


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_sweep_deletes_only_its_own_temporaries(failing_sweep):
    out, _, before, before_points = failing_sweep
    assert_foreign_untouched(out, before)
    assert_foreign_untouched(out / "points", before_points)
    assert not (out / ".results.csv.k2j4h6g8.tmp").exists()
    assert not (out / "points" / ".0123456789abcdef.json.abcdefgh.tmp").exists()


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_failing_sweep_point_is_a_recorded_result(failing_sweep):
    out, res, _, _ = failing_sweep
    assert res.returncode == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr and "Compute Failed" not in res.stderr, res.stderr[-3000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "1 of 2 sweep point(s) failed" in lines[0] and "point 2" in lines[0], res.stderr
    assert "diverged" in lines[0]
    man = json.loads((out / "sweep.json").read_text())
    assert man["status"] == "partial"
    assert [(f["point"], f["params"]) for f in man["failed"]] == [(2, {"cpg.k": 1000.0})]
    assert "diverged" in man["failed"][0]["error"]
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 8 and {r["cpg.k"] for r in rows} == {1.0}  # the other point finished
    assert "point 2 (cpg.k = 1000)" in (out / "summary.txt").read_text()


def test_temporary_name_pattern_is_exact():
    assert io.is_temporary(".scores.json.abcdefgh.tmp") and io.is_temporary(".a.npz.x1y2z3w4.npz.tmp")
    for name in (".settings.tmpl", ".notes.tmp.bak", "scores.json.abcdefgh.tmp", ".x.tmp", ".a.b.c.tmpx"):
        assert not io.is_temporary(name), name
    assert not io.is_temporary(".mine.json.abcdefgh.tmp", ["sweep.json"])
    with io.atomic_path(Path(tempfile.mkdtemp()) / "r.json") as tmp:  # the writer's own names match
        assert io.is_temporary(tmp, ["r.json"])


# ---------------------------------------------------------------- 2: full disk, a folder in the way
@pytest.fixture
def full_disk(monkeypatch):
    """Every temporary file of cpg_mj.util.io is a symlink to /dev/full: writes fail with ENOSPC."""
    real_mkstemp, real_chmod = tempfile.mkstemp, os.chmod

    def mkstemp(*a, **k):
        fd, path = real_mkstemp(*a, **k)
        os.close(fd)
        os.unlink(path)
        os.symlink("/dev/full", path)
        return os.open(path, os.O_WRONLY), path

    def chmod(path, mode, *a, **k):  # never chmod /dev/full itself
        if not os.path.islink(path):
            real_chmod(path, mode, *a, **k)

    monkeypatch.setattr(io.tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(io.os, "chmod", chmod)


def no_symlinks_left(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.is_symlink()]


@pytest.mark.parametrize("command", ["signals", "simulate", "evaluate", "paper", "sweep"])
def test_full_disk_is_one_line_naming_the_path(tmp_path, capsys, full_disk, command):
    grid = tmp_path / "g.toml"
    grid.write_text("[fixed]\nseconds = 3.0\nseeds = 1\n[sweep]\ncpg.k = [1.0]\n")
    argv = {
        "signals": ["signals", "--schedule", "0:walk", "--steps", "50", "--out", tmp_path / "o" / "s.npz"],
        "simulate": ["simulate", "--mode", "trot", "--seconds", "1", "--out", tmp_path / "o" / "r.npz"],
        "evaluate": ["evaluate", *SHORT, "--out", tmp_path / "o" / "run"],
        "paper": ["paper", "--out", tmp_path / "o" / "paper"],
        "sweep": ["sweep", "--grid", grid, "--out", tmp_path / "o" / "sw", "--quiet"],
    }[command]
    (tmp_path / "o").mkdir()
    rc, _, err = run(capsys, *argv)
    assert rc != 0
    line = one_line_error(err)
    assert "No space left on device" in line and str(tmp_path / "o") in line, line
    assert no_symlinks_left(tmp_path)
    results = [p for p in (tmp_path / "o").rglob("*") if p.is_file()]
    assert results == [], results  # no result file at all, let alone a half-written one


def test_a_folder_where_a_result_file_should_go(tmp_path):
    (tmp_path / "scores.json").mkdir()
    with pytest.raises(io.OutputError, match=r"cannot write .*scores.json"):
        io.write_json(tmp_path / "scores.json", {"a": 1})
    assert [p.name for p in tmp_path.iterdir()] == ["scores.json"]


def test_os_error_during_work_is_one_line(capsys, monkeypatch):
    import cpg_mj.cli as cli_mod

    def boom(args):
        raise PermissionError(13, "Permission denied", "/some/where/file.npz")

    monkeypatch.setattr(cli_mod, "cmd_modes", boom)
    rc, _, err = run(capsys, "modes")
    assert rc == 1 and one_line_error(err) == "cpg-mj: error: /some/where/file.npz: Permission denied"


# ---------------------------------------------------------------- 3: a tiny frequency
def test_tiny_frequency_is_refused_at_once(tmp_path):
    res = cli("simulate", "--frequency", "1e-300", "--mode", "trot", "--seconds", "1", "--out", tmp_path / "x.npz",
              timeout=60)
    assert res.returncode == 2
    line = one_line_error(res.stderr)
    assert "RK4 network steps" in line and "frequency" in line
    assert not (tmp_path / "x.npz").exists()


# ---------------------------------------------------------------- 4: n = 7, 8
def _constraints_file(tmp_path, n, kinds):
    body = f"n = {n}\n" + "".join(f"[[constraint]]\n{k}\n" for k in kinds)
    f = tmp_path / f"c{n}.toml"
    f.write_text(body)
    return f


def _enumerate_with_peak(path):
    """The modes a constraints file admits, and the peak traced memory (bytes) of finding them."""
    n, cons = load_constraints(path)
    tracemalloc.start()
    try:
        modes = enumerate_modes(n, cons)
        return modes, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_n8_enumerates_in_bounded_memory(tmp_path):
    f = _constraints_file(tmp_path, 8, ["kind = 'fixed'\ncpg = 1\nc = [1, 0]", "kind = 'sum_zero'",
                                        "kind = 'single_target'"])
    modes, peak = _enumerate_with_peak(f)
    assert len(modes) == 1225 and all(m.c[0] == (1, 0) for m in modes)
    assert all(sum(r[0] for r in m.c) == 0 and sum(r[1] for r in m.c) == 0 for m in modes)
    assert peak < 50e6, peak


def test_n7_without_row_constraints_scans_in_chunks(tmp_path):
    """No constraint prunes a row: all 3^14 candidates are checked, a chunk at a time."""
    f = _constraints_file(tmp_path, 7, ["kind = 'sum_zero'",
                                        "kind = 'linear'\nexpr = 'c11 + c21 + c31 + c41 + c51 + c61 + c71 == 7'"])
    modes, peak = _enumerate_with_peak(f)
    assert modes == []  # seven 1s cannot sum to 0
    assert peak < 100e6, peak  # the old code held all 3^14 matrices at once: ~0.6 GB


def test_too_many_modes_refused_with_one_line(tmp_path, capsys):
    f = _constraints_file(tmp_path, 8, ["kind = 'sum_zero'"])
    rc, out, err = run(capsys, "modes", "--constraints", f)
    assert rc == 2 and "more than 100000" in one_line_error(err) and out == ""


# ---------------------------------------------------------------- 5: grid bounds and size
@pytest.mark.parametrize("key, value, needle", [
    ("seconds", 1e9, "seconds must be <= 3600"),
    ("seeds", 100000, "seeds must be <= 100"),
    ("frequency_hz", 1e-9, "RK4 network steps"),
    ("settle_cycles", 1e12, "settle_cycles must be <= "),
    ("added_mass_kg", 1e300, "added_mass_kg must be <= "),
])
def test_grid_values_have_the_cli_bounds(key, value, needle):
    with pytest.raises(GridError, match=needle):
        parse_grid({"fixed": {key: value}, "sweep": {"cpg.k": [1.0]}})
    with pytest.raises(GridError, match=needle):
        parse_grid({"sweep": {key: [value]}})


def test_grid_size_is_capped_before_any_work():
    with pytest.raises(GridError, match=r"9000000 points \(3000 x 3000\); at most"):
        parse_grid({"sweep": {"cpg.k": [1.0 + i for i in range(3000)],
                              "mapping.hip_amplitude": [0.1 + i * 1e-5 for i in range(3000)]}})


# ---------------------------------------------------------------- 6: deep nesting, huge values
DEEP = "x = " + "[" * 500 + "1" + "]" * 500 + "\n"


def test_deeply_nested_toml_is_one_line_everywhere(tmp_path, capsys):
    f = tmp_path / "deep.toml"
    f.write_text(DEEP)
    for argv in (["modes", "--constraints", f], ["evaluate", *SHORT, "--weights", f, "--out", tmp_path / "r"],
                 ["sweep", "--grid", f, "--out", tmp_path / "s"]):
        rc, _, err = run(capsys, *argv)
        assert rc == 2 and "nested more than" in one_line_error(err), argv
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep.toml"]


def test_deeply_nested_manifest_is_refused(tmp_path):
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    (run_dir / "manifest.json").write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(CpgMjError) as e:
        report.read_run(run_dir)
    assert len(str(e.value)) < 400 and "\n" not in str(e.value)


def test_huge_value_is_quoted_as_an_excerpt(tmp_path, capsys):
    f = tmp_path / "big.toml"
    f.write_text("n = [" + ", ".join(["0"] * 50000) + "]\n")
    rc, _, err = run(capsys, "modes", "--constraints", f)
    assert rc == 2 and "n must be an integer" in one_line_error(err)
    f.write_text("n = [" + ", ".join(["0"] * 2_000_000) + "]\n")  # 6 MB
    rc, _, err = run(capsys, "modes", "--constraints", f)
    assert rc == 2 and "larger than" in one_line_error(err)


# ---------------------------------------------------------------- 7: a run folder holds one run
def manifest_files(folder: Path) -> set:
    return set(json.loads((folder / "manifest.json").read_text())["files"])


def files_in(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and p.name != "manifest.json"}


class _StubCamera:
    """Stands in for render.Camera: the run folder logic, not rendering, is tested here
    (tests/test_evaluate.py renders real videos)."""

    def __init__(self, *a, **k):
        pass

    def frame(self, *a, **k):
        return None

    def close(self):
        pass


def test_rerun_replaces_the_previous_run_as_a_whole(tmp_path, capsys, monkeypatch):
    from cpg_mj.output import render

    monkeypatch.setattr(render, "gl_problem", lambda: None)
    monkeypatch.setattr(render, "Camera", _StubCamera)
    monkeypatch.setattr(render, "write_video", lambda cam, rec, path, name, **kw: io.write_text(path, name))
    monkeypatch.setattr(render, "contact_sheet", lambda frames, path: io.write_text(path, "sheet"))
    out = tmp_path / "R"
    # --jobs 1: the videos are made in this process, so the stubs above stand in for them
    # (with worker processes the real renderer would run there)
    rc, _, err = run(capsys, "evaluate", "--seconds", "3", "--seeds", "2", "--quiet", "--jobs", "1", *TWO_MODES,
                     "--out", out)
    assert rc == 0, err
    assert (out / "recordings" / "trot_seed1.npz").is_file() and (out / "videos" / "trot.mp4").is_file()
    (out / "notes.txt").write_text("my notes")  # the user's own file in the run folder
    before = snapshot(out)["notes.txt"]
    rc, _, err = run(capsys, "evaluate", *SHORT, "--out", out)
    assert rc == 0, err
    assert not list(out.rglob("*_seed1.npz")) and not (out / "videos").exists()
    assert not (out / "contact_sheet.png").exists()
    assert manifest_files(out) == files_in(out) - {"notes.txt"}  # the manifest vouches only for this run
    assert snapshot(out)["notes.txt"] == before
    assert report.read_run(out)["seeds"] == [0]


def test_non_empty_folder_that_is_not_a_run_is_refused(tmp_path, capsys):
    for command in (["evaluate", *SHORT], ["paper"]):
        out = tmp_path / command[0]
        before = put_foreign(out)
        (out / "summary.json").write_text('{"mine": true}')
        before["summary.json"] = snapshot(out)["summary.json"]
        t0 = time.time()
        rc, _, err = run(capsys, *command, "--out", out)
        assert rc == 2 and "not empty" in one_line_error(err)
        assert time.time() - t0 < 30  # refused before the work, not after
        assert snapshot(out) == before


@pytest.fixture(scope="module")
def paper_rerun(tmp_path_factory):
    """``cpg-mj paper`` into a fresh folder, the user's files added, ``paper`` again into it:
    (folder, files of the first run, the user's files as added). Shared by the two tests
    below, which only read it."""
    import contextlib
    import io as stdio

    out = tmp_path_factory.mktemp("paper") / "P"
    with contextlib.redirect_stdout(stdio.StringIO()), contextlib.redirect_stderr(stdio.StringIO()):
        from cpg_mj.cli import main

        assert main(["paper", "--out", str(out)]) == 0  # a fresh run folder ...
        first = files_in(out)
        mine = put_foreign(out)  # ... the user adds files to it, then reruns into it
        assert main(["paper", "--out", str(out)]) == 0
    return out, first, mine


def test_paper_rerun_replaces_its_files(paper_rerun):
    out, first, _ = paper_rerun
    assert files_in(out) - set(FOREIGN) == first == manifest_files(out)


@pytest.mark.parametrize("command", [["evaluate", *SHORT], ["paper"], ["simulate", "--mode", "trot"],
                                     ["signals", "--schedule", "0:walk", "--steps", "10"], ["sweep", "--grid", "g"]])
def test_empty_out_is_refused(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "summary.json").write_text("{}")
    rc, _, err = run(capsys, *command, "--out", "")
    assert rc == 2 and "--out must not be empty" in one_line_error(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


# ---------------------------------------------------------------- 9: interrupting a sweep
INTERRUPT_GRID = """
[fixed]
seconds = 3.0
seeds = 1
[sweep]
frequency_hz = [1.5, 1.75, 2.0, 2.25, 2.5, 2.75]
"""


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
@pytest.mark.parametrize("target", ["main process", "process group"])
def test_interrupted_sweep_stops_with_one_line_and_keeps_points(tmp_path, target):
    grid = tmp_path / "g.toml"
    grid.write_text(INTERRUPT_GRID)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cpg_mj", "sweep", "--grid", str(grid), "--out", str(out),
                             "--workers", "1", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        deadline = time.time() + 120
        while not list((out / "points").glob("*.json")) if (out / "points").is_dir() else True:
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline
            time.sleep(0.05)
        if target == "main process":
            os.kill(proc.pid, signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "sweep interrupted" in lines[0] and "Traceback" not in err, err
    man = json.loads((out / "sweep.json").read_text())
    assert man["status"] == "interrupted"
    kept = list((out / "points").glob("*.json"))
    assert 1 <= len(kept) < 6 and man["computed"] == len(kept)
    for p in kept:
        assert len(json.loads(p.read_text())["rows"]) == 8


# ---------------------------------------------------------------- rough edges
def test_every_mode_falls_nothing_selected(tmp_path, capsys):
    rc, out, err = run(capsys, "evaluate", *SHORT, "--k", "50", "--out", tmp_path / "r")
    assert rc == 1
    assert "selected: none" in out and "nothing selected" in err
    assert json.loads((tmp_path / "r" / "scores.json").read_text())["selected"] is None


def test_divergence_is_not_a_fall():
    from cpg_mj.selection.evaluation import is_simulation_failure

    rows = [{"name": "trot", "upright": False, "fell_at": 1.0, "failed": True, "score": 0.0, "score_std": 0.0,
             **{k: 0.0 for k in ("stability", "energy", "speed", "gait", "forward_speed_mps", "work_j",
                                 "roll_rms_deg", "pitch_rms_deg", "phase_error_cycles")},
             "cost_of_transport": float("inf")}]
    assert "FAILED 1.0 s" in report.ranking_table(rows) and "FELL" not in report.ranking_table(rows)
    assert is_simulation_failure("CPG network diverged at t = 1.00 s")
    assert not is_simulation_failure("torso_up 0.688 < 0.7 at t=1.030 s")


@pytest.mark.parametrize("argv, needle", [
    (["bench", "--sizes", ""], "--sizes must be integers"),
    (["signals", "--schedule", "0:walk", "--steps", "10", "--A", "1_0", "--out", "{d}/s.npz"], "must be a number"),
    (["simulate", "--mode", "trot", "--seconds", "1_0", "--out", "{d}/s.npz"], "must be a number"),
    (["simulate", "--mode", "trot", "--seconds", "3", "--out", "{d}/" + "n" * 244 + ".npz"], "name too long"),
    (["evaluate", *SHORT, "--out", "{d}/" + "n" * 260], "name too long"),
])
def test_rough_edges_refused_before_the_work(tmp_path, capsys, monkeypatch, argv, needle):
    import cpg_mj.cli.commands
    import cpg_mj.selection.evaluation
    import cpg_mj.sim.simulation

    def no_work(*a, **k):
        raise AssertionError("the simulation ran before the input was checked")

    monkeypatch.setattr(cpg_mj.sim.simulation, "simulate", no_work)
    monkeypatch.setattr(cpg_mj.selection.evaluation, "simulate", no_work)
    monkeypatch.setattr(cpg_mj.cli.commands, "sim_simulate", no_work)
    rc, _, err = run(capsys, *[a.replace("{d}", str(tmp_path)) for a in argv])
    assert rc == 2 and needle in one_line_error(err)
    assert list(tmp_path.iterdir()) == []


def test_read_run_refuses_deleted_recordings(tmp_path, capsys):
    out = tmp_path / "r"
    assert run(capsys, "evaluate", *SHORT, "--out", out)[0] == 0
    report.read_run(out)
    (out / "recordings" / "walk_seed0.npz").unlink()
    with pytest.raises(CpgMjError, match="missing"):
        report.read_run(out)


def test_empty_mujoco_gl_means_unset():
    code = "import os, cpg_mj; print(os.environ['MUJOCO_GL'])"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "MUJOCO_GL": ""}, check=False)
    assert res.stdout.strip() == "egl", res.stderr


# ---------------------------------------------------------------- no command touches files it did not write
def test_no_command_changes_a_file_it_did_not_write(tmp_path, capsys, paper_rerun):
    d = tmp_path / "o"
    before = put_foreign(d)
    assert run(capsys, "signals", "--schedule", "0:walk", "--steps", "20", "--out", d / "s.npz")[0] == 0
    assert run(capsys, "simulate", "--mode", "trot", "--seconds", "1", "--out", d / "r.npz")[0] in (0, 1)
    assert_foreign_untouched(d, before)
    out = tmp_path / "evaluate"
    assert run(capsys, "evaluate", *SHORT, "--out", out)[0] == 0  # a fresh run folder ...
    mine = put_foreign(out)  # ... the user adds files to it, then reruns into it
    assert run(capsys, "evaluate", *SHORT, "--out", out)[0] == 0
    assert_foreign_untouched(out, mine)
    assert not set(FOREIGN) & manifest_files(out)
    out, _, mine = paper_rerun  # the same for paper (the run shared with test_paper_rerun_replaces_its_files)
    assert_foreign_untouched(out, mine)
    assert not set(FOREIGN) & manifest_files(out)


def test_command_saturation_is_a_metric_and_a_warning(tmp_path, capsys):
    rc, _, err = run(capsys, "evaluate", *SHORT, "--hip-amplitude", "1.57", "--out", tmp_path / "r")
    assert "hip targets pinned at their actuator limit" in err and "trot" in err
    rows = json.loads((tmp_path / "r" / "scores.json").read_text())["modes"]
    assert all(0.2 < r["hip_saturation"] < 0.6 for r in rows), [r["hip_saturation"] for r in rows]
    rc, _, err = run(capsys, "evaluate", *SHORT, "--out", tmp_path / "d")
    assert rc == 0 and "pinned" not in err
    assert all(r["hip_saturation"] == 0 for r in json.loads((tmp_path / "d" / "scores.json").read_text())["modes"])


def test_rerun_after_a_full_disk_failure_works(tmp_path, capsys, monkeypatch):
    out = tmp_path / "R"
    real = io.atomic_path
    calls = []

    def failing(path, suffix=""):
        calls.append(path)
        if len(calls) == 3:  # the third file: the run folder holds a "writing" manifest and a recording
            raise io.OutputError(f"cannot write {path}: No space left on device")
        return real(path, suffix)

    monkeypatch.setattr(io, "atomic_path", failing)
    rc, _, err = run(capsys, "evaluate", *SHORT, "--out", out)
    assert rc == 2 and "No space left on device" in one_line_error(err)
    with pytest.raises(CpgMjError, match="not complete"):
        report.read_run(out)
    monkeypatch.setattr(io, "atomic_path", real)
    rc, _, err = run(capsys, "evaluate", *SHORT, "--out", out)
    assert rc == 0, err
    assert manifest_files(out) == files_in(out)
