"""Parameter sweeps: same scores as evaluate, resumable after a kill, hashes that never
mix configurations, bad grids refused before any work."""

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from cpg_mj.metrics.measures import json_safe
from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.robots.legs import LegMapping
from cpg_mj.scale.sweep import (
    GridError,
    build_table,
    config_json,
    environment,
    heatmap,
    load_grid,
    parse_grid,
    point_hash,
    run_sweep,
    summarize,
)
from cpg_mj.selection.evaluation import EvalConfig
from cpg_mj.sim.config import SimConfig
from cpg_mj.studies.evaluate import run_evaluation

NAMES = [m.name for m in PAPER_MODES]
SECONDS = 3.5  # the shortest run evaluate accepts is settle (2 s) + 1 s

TINY = f"""
[fixed]
seconds = {SECONDS}
seeds = 1
mapping.knee_lift = 0.35

[sweep]
frequency_hz = [1.5, 2.0]
"""


def write(path, text):
    path.write_text(text)
    return path


def cli(*args, cwd=None, **kw):
    return subprocess.run([sys.executable, "-m", "cpg_mj", *args], check=False, capture_output=True,
                          text=True, cwd=cwd, timeout=300, **kw)


def table(out):
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def no_temp_files(out):
    return [p for p in out.rglob("*") if p.name.startswith(".") and (".tmp" in p.name or p.name.endswith(".lock"))]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    grid = load_grid(write(d / "tiny.toml", TINY))
    res = run_sweep(grid, d / "out", workers=2, progress=False)
    return grid, res


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_scores_are_those_of_evaluate_bit_for_bit(tiny):
    grid, res = tiny
    rows = table(res.out)
    assert len(rows) == 2 * len(NAMES)
    with open(res.out / "results.csv") as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == len(rows)
    for f_hz, point in zip((1.5, 2.0), grid.points):
        # the same point built by hand, run by evaluate's own function on all cores
        cfg = EvalConfig(sim=SimConfig(seconds=SECONDS, frequency_hz=f_hz,
                                       mapping=LegMapping(hip_amplitude=0.25, knee_lift=0.35, duty_factor=0.7)),
                         seeds=1)
        assert config_json(cfg) == point.config_json
        ref = run_evaluation(cfg, progress=False)
        rec = json.loads((res.out / "points" / f"{point.hash}.json").read_text())
        assert rec["rows"] == json_safe(ref.rows)  # every field, same ranking
        assert rec["selected"] == ref.selection.mode
        assert rec["nthread"] == 1  # two workers: one batch thread per task
        mine = {r["mode"]: r for r in rows if r["point"] == point.hash}
        mine_csv = {r["mode"]: r for r in csv_rows if r["point"] == point.hash}
        assert set(mine) == set(NAMES)
        for rank, r in enumerate(ref.rows, 1):
            m = mine[r["name"]]
            assert m["frequency_hz"] == f_hz and m["rank"] == rank
            assert m["winner"] == (r["name"] == ref.selection.mode)
            for k in ("score", "stability", "energy", "speed", "gait", "forward_speed_mps", "work_j"):
                assert m[k] == r[k], k  # exact equality, no tolerance
                assert float(mine_csv[r["name"]][k]) == r[k], k
            assert m["upright"] == r["upright"] and m["fell_at"] == r["fell_at"]
            assert mine_csv[r["name"]]["winner"] == str(m["winner"])
        assert sum(m["winner"] for m in mine.values()) == 1


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_output_folder_holds_summary_and_heat_map(tiny):
    grid, res = tiny
    out = res.out
    png = (out / "winners.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    assert sum(summary["counts"].values()) == 2
    assert [w["point"] for w in summary["winners"]] == [p.hash for p in grid.points]
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["status"] == "complete"
    assert [p["hash"] for p in manifest["points"]] == [p.hash for p in grid.points]
    assert "winners:" in (out / "summary.txt").read_text()
    assert not no_temp_files(out)


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_changed_parameter_gives_new_hashes_and_never_mixes_rows(tiny, tmp_path):
    grid, res = tiny
    old = {p.hash for p in grid.points}
    changed = load_grid(write(tmp_path / "changed.toml", TINY.replace("knee_lift = 0.35", "knee_lift = 0.3")))
    new = {p.hash for p in changed.points}
    assert not old & new
    res2 = run_sweep(changed, res.out, workers=1, progress=False)
    assert res2.computed == 2 and res2.skipped == 0
    rows = table(res.out)
    assert {r["point"] for r in rows} == new and len(rows) == 2 * len(NAMES)
    assert {p.stem for p in (res.out / "points").glob("*.json")} == old | new  # old files kept, unread
    # the original grid again: nothing to compute, and only its own rows
    res3 = run_sweep(grid, res.out, workers=1, progress=False)
    assert res3.computed == 0 and res3.skipped == 2
    assert {r["point"] for r in table(res.out)} == old


def test_hash_covers_the_resolved_config_and_versions(tmp_path):
    a = load_grid(write(tmp_path / "a.toml", "[fixed]\nseconds = 4\n[sweep]\ncpg.k = [1, 2]\n"))
    b = load_grid(write(tmp_path / "b.toml", "[fixed]\nseconds = 4.0\n[sweep]\ncpg.k = [1.0, 2.0]\n"))
    assert [p.hash for p in a.points] == [p.hash for p in b.points]  # same resolved config
    for text in ("[fixed]\nseconds = 4\nfriction = 0.8\n[sweep]\ncpg.k = [1, 2]\n",
                 "[fixed]\nseconds = 4\ncpg.dead_zone = 'soft'\n[sweep]\ncpg.k = [1, 2]\n",
                 "[fixed]\nseconds = 4\nweights.gait = 0.5\n[sweep]\ncpg.k = [1, 2]\n",
                 "[fixed]\nseconds = 4\nseeds = 2\n[sweep]\ncpg.k = [1, 2]\n"):
        c = load_grid(write(tmp_path / "c.toml", text))
        assert not {p.hash for p in c.points} & {p.hash for p in a.points}, text
    p = a.points[0]
    env = environment(p.config.sim.robot)
    assert point_hash(p.config_json, env) == p.hash
    assert point_hash(p.config_json, {**env, "cpg_mj": "0.0.0-other"}) != p.hash


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_killed_sweep_resumes_with_every_point_once(tmp_path):
    grid_text = f"""
[fixed]
seconds = {SECONDS}
seeds = 1
modes = ["walk", "trot"]
[sweep]
frequency_hz = [1.5, 2.0, 2.5]
"""
    # three points (of two modes: what is killed and resumed is the point, not its modes):
    # killed once the first is written; the resume runs the rest, one of them over a
    # truncated file
    gfile = write(tmp_path / "kill.toml", grid_text)
    grid = load_grid(gfile)
    hashes = {p.hash for p in grid.points}
    out = tmp_path / "out"
    points = out / "points"
    args = ["sweep", "--grid", str(gfile), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen([sys.executable, "-m", "cpg_mj", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 120
        while not list(points.glob("*.json")):
            assert proc.poll() is None, "the sweep ended before writing a point"
            assert time.time() < deadline, "no point file after 120 s"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        try:  # the workers of the killed run, if any still live (they exit with their parent)
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    before = {p.name: p.read_bytes() for p in points.glob("*.json")}
    assert 1 <= len(before) < len(hashes)
    assert not (out / "results.jsonl").exists()
    # what a kill in the middle of a write leaves, and a file someone truncated
    write(points / f".{min(hashes)}.json.abc123.tmp", '{"hash": "')
    todo = sorted(hashes - {n[:-5] for n in before})
    write(points / f"{todo[0]}.json", '{"hash": "' + todo[0])

    res = cli(*args)
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"{len(before)} finished before, {len(hashes) - len(before)} to run" in res.stderr
    files = sorted(points.glob("*.json"))
    assert {p.stem for p in files} == hashes
    for p in files:
        rec = json.loads(p.read_text())
        assert rec["hash"] == p.stem and sorted(r["name"] for r in rec["rows"]) == ["trot", "walk"]
    for name, data in before.items():
        assert (points / name).read_bytes() == data, "a finished point was recomputed"
    rows = table(out)
    assert len(rows) == len(hashes) * 2
    assert len({(r["point"], r["mode"]) for r in rows}) == len(rows)
    assert {r["point"] for r in rows} == hashes
    assert sum(r["winner"] for r in rows) == len(hashes)
    assert not no_temp_files(out)
    for f in out.rglob("*.json"):
        json.loads(f.read_text())


BAD = {
    "unknown parameter": "[fixed]\nseconds = 4\n[sweep]\nfrequency = [1.0, 2.0]\n",
    "unknown mapping field": "[sweep]\nmapping.hip_swing = [0.2]\n",
    "negative frequency": "[fixed]\nseconds = 4\n[sweep]\nfrequency_hz = [2.0, -1.0]\n",
    "dead zone nope": "[sweep]\ncpg.dead_zone = ['upper', 'nope']\n",
    "non-list sweep value": "[sweep]\nfrequency_hz = 2.0\n",
    "malformed toml": "[sweep\nfrequency_hz = [2.0]\n",
    "string for a number": "[fixed]\ncpg.k = '1'\n[sweep]\nfrequency_hz = [2.0]\n",
    "list in fixed": "[fixed]\nfrequency_hz = [1, 2]\n[sweep]\ncpg.k = [1.0]\n",
    "empty list": "[sweep]\nfrequency_hz = []\n",
    "out of range duty factor": "[sweep]\nmapping.duty_factor = [0.5, 1.5]\n",
    "too short for the settle time": "[fixed]\nseconds = 2.5\n[sweep]\ncpg.k = [1.0]\n",
    "control period not a multiple of the timestep": "[fixed]\ncontrol_hz = 33.0\n[sweep]\ncpg.k = [1.0]\n",
    "network step too small": "[sweep]\ncpg.dt = [0.1, 0.00001]\n",
    "unknown table": "[fixd]\nseconds = 4\n[sweep]\ncpg.k = [1.0]\n",
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_grid_is_refused_before_any_work(tmp_path, name, monkeypatch, capsys):
    from cpg_mj.cli import main

    gfile = write(tmp_path / "bad.toml", BAD[name])
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    for extra in (["--out", str(out)], []):  # explicit folder, and the default one under cwd
        rc = main(["sweep", "--grid", str(gfile), *extra])
        res = capsys.readouterr()
        assert rc == 2, (name, res.out, res.err)
        lines = res.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cpg-mj: error: grid file "), res.err
        assert "Traceback" not in res.err and res.out == ""
        assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def test_a_bad_grid_is_refused_in_a_fresh_process_too(tmp_path):
    gfile = write(tmp_path / "bad.toml", BAD["unknown parameter"])
    res = cli("sweep", "--grid", str(gfile), cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.startswith("cpg-mj: error: grid file ") and res.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_bad_grid_messages_name_the_problem(tmp_path):
    def err(text):
        with pytest.raises(GridError) as e:
            load_grid(write(tmp_path / "g.toml", text))
        return str(e.value)

    assert "did you mean 'frequency_hz'" in err(BAD["unknown parameter"])
    assert "frequency_hz must be > 0" in err(BAD["negative frequency"]) and "point 2 of 2" in err(BAD["negative frequency"])
    assert "dead_zone must be one of" in err(BAD["dead zone nope"])
    assert "must be a list of values" in err(BAD["non-list sweep value"])
    assert "invalid TOML" in err(BAD["malformed toml"])
    assert "repeats the value" in err("[sweep]\ncpg.k = [1.0, 2.0, 1.0]\n")
    assert "both in [fixed] and in [sweep]" in err("[fixed]\ncpg.k = 1.0\n[sweep]\ncpg.k = [1.0]\n")


def _synthetic_rows(grid, winner_of):
    """Rows as build_table makes them, with a chosen winner per point."""
    rows = []
    for p in grid.points:
        w = winner_of(p.values)
        for i, m in enumerate([w] + [n for n in NAMES if n != w]):
            rows.append({**p.values, "point": p.hash, "mode": m, "rank": i + 1, "winner": i == 0,
                         "score": 0.7 - 0.01 * i, "upright": True})
    return rows


def test_summary_and_heat_map_aggregate_extra_parameters_by_majority(tmp_path):
    grid = parse_grid({"fixed": {"seconds": 4.0},
                       "sweep": {"frequency_hz": [1.5, 2.0], "cpg.k": [0.5, 1.0], "friction": [0.5, 0.8, 1.2]}})
    assert len(grid.points) == 12 and list(grid.swept) == ["frequency_hz", "cpg.k", "friction"]

    def winner_of(v):  # trot at 2 Hz except at friction 0.5; walk at 1.5 Hz
        if v["frequency_hz"] == 2.0:
            return "bound" if v["friction"] == 0.5 else "trot"
        return "walk"

    rows = _synthetic_rows(grid, winner_of)
    summary, text = summarize(grid, rows)
    assert summary["counts"] == {"walk": 6, "trot": 4, "bound": 2}
    assert summary["heatmap"]["aggregated_over"] == ["friction"]
    cells = {(c["frequency_hz"], c["cpg.k"]): c for c in summary["heatmap"]["cells"]}
    assert cells[(2.0, 0.5)]["mode"] == "trot" and (cells[(2.0, 0.5)]["count"], cells[(2.0, 0.5)]["n"]) == (2, 3)
    assert cells[(1.5, 1.0)]["mode"] == "walk" and cells[(1.5, 1.0)]["count"] == 3
    assert summary["regions"]["bound"]["friction"] == [0.5]
    assert "majority over friction" in text
    png = heatmap(grid, rows, tmp_path / "w.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_build_table_uses_only_the_grid_points(tiny):
    grid, res = tiny
    records = {p.hash: json.loads((res.out / "points" / f"{p.hash}.json").read_text()) for p in grid.points}
    sub = dataclasses.replace(grid, points=grid.points[:1])
    rows, cols = build_table(sub, records)
    assert {r["point"] for r in rows} == {grid.points[0].hash}
    assert cols[:5] == ["frequency_hz", "point", "mode", "rank", "winner"]


def test_import_and_other_commands_do_not_need_dask():
    code = ("import sys, cpg_mj, cpg_mj.cli, cpg_mj.scale.sweep; cpg_mj.cli.build_parser(); "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"
