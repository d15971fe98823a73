"""The command-line contract: output formats, one-line errors, nothing half-written."""

import json
import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.cli import main
from cpg_mj.network import phase


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "cpg_mj", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def assert_one_line_error(res):
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("cpg-mj: error: ")
    assert "Traceback" not in res.stderr


def test_modes_json():
    res = run("modes", "--json")
    assert res.returncode == 0, res.stderr
    modes = json.loads(res.stdout)
    assert [m["name"] for m in modes] == ["walk", "trot", "bound", "gallop", "mode1", "mode2", "mode3", "mode4"]
    assert modes[0]["c"] == [1, 0, -1, 0, 0, 1, 0, -1]


def test_modes_with_constraints_file(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text('n = 2\n[[constraint]]\nkind = "fixed"\ncpg = 1\nc = [1, 0]\n'
                 '[[constraint]]\nkind = "single_target"\n')
    assert main(["modes", "--json", "--constraints", str(f)]) == 0
    modes = json.loads(capsys.readouterr().out)
    assert sorted(m["name"] for m in modes) == ["q00", "q01", "q02", "q03"]


def test_signals_writes_the_contract_arrays(tmp_path):
    out = tmp_path / "s.npz"
    res = run("signals", "--schedule", "0:bound,1500:mode4,2000:trot", "--steps", "3000", "--out", str(out))
    assert res.returncode == 0, res.stderr
    d = np.load(out)
    assert d["t"].shape == (3000,) and d["x"].shape == (3000, 4) and d["b"].shape == (3000, 4)
    assert d["x_r"].shape == (3000,) and d["dx_r"].shape == (3000,)
    assert np.array_equal(d["t"], np.arange(3000))


def test_signals_is_deterministic_across_processes(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for f in (a, b):
        assert run("signals", "--schedule", "0:[1,0,-1,0,0,1,0,-1],700:gallop", "--steps", "1500",
                   "--dt", "0.05", "--out", str(f)).returncode == 0
    da, db = np.load(a), np.load(b)
    for k in da.files:
        assert np.array_equal(da[k], db[k]), k


def test_signals_parameter_flags_take_effect(tmp_path, capsys):
    out = tmp_path / "s.npz"
    assert main(["signals", "--schedule", "0:walk", "--steps", "4000", "--A", "0.75", "--B", "2",
                 "--dt", "0.05", "--out", str(out)]) == 0
    x = np.load(out)["x"][-1000:]
    assert abs(0.5 * (x.max() - x.min()) - 1.5) < 0.05
    r = phase.measure(x, 0.05)
    assert np.allclose(r.periods, np.pi, rtol=0.02)


@pytest.mark.parametrize(
    "args",
    [
        ["signals", "--schedule", "0:wlak", "--steps", "10"],
        ["signals", "--schedule", "5:bound", "--steps", "10"],
        ["signals", "--schedule", "0:bound,0:trot", "--steps", "10"],
        ["signals", "--schedule", "0:[1,0,2,0,0,1,0,-1]", "--steps", "10"],
        ["signals", "--schedule", "0:[1,0,-1,0]", "--steps", "10"],
        ["signals", "--schedule", "0:bound,50:trot", "--steps", "10"],
        ["signals", "--schedule", "0:bound", "--steps", "0"],
        ["signals", "--schedule", "0:bound", "--steps", "ten"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--A", "0"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--A", "-1"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--B", "0"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--eps", "-0.2"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--k", "-1"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--dt", "0"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--dt", "nan"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--A", "inf"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--eps", "x"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--dead-zone", "lower"],
        ["signals", "--schedule", "0:bound", "--steps", "10", "--tau", "-1"],
        ["signals", "--schedule", "0:bound", "--steps", "200", "--dt", "5"],
        ["signals", "--steps", "10"],
        ["modes", "--bogus"],
        ["frobnicate"],
    ],
)
def test_bad_input_one_line_error_and_no_file(tmp_path, args, forked_cli):
    out = tmp_path / "s.npz"
    full = args + (["--out", str(out)] if args[0] == "signals" else [])
    res = forked_cli.run(*full)  # a process per case (forked: the fresh-process path is tested above)
    assert_one_line_error(res)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output(tmp_path, forked_cli):
    res = forked_cli.run("signals", "--schedule", "0:bound", "--steps", "10", "--out", str(tmp_path / "no" / "s.npz"))
    assert_one_line_error(res)
    res = forked_cli.run("signals", "--schedule", "0:bound", "--steps", "10", "--out", str(tmp_path))
    assert_one_line_error(res)


def test_bad_constraints_file_cli(tmp_path, forked_cli):
    f = tmp_path / "c.toml"
    f.write_text("n = 4\n[[constraint]]\nkind = 'fixed'\n")
    assert_one_line_error(forked_cli.run("modes", "--constraints", str(f)))
    assert_one_line_error(forked_cli.run("modes", "--constraints", str(tmp_path / "missing.toml")))


def test_paper_reproduction_writes_figures(tmp_path):
    res = run("paper", "--out", str(tmp_path / "paper"))
    assert res.returncode == 0, res.stderr
    for f in ["table3_modes.json", "table3_gaits.png", "fig4_walk.png", "fig6_switching.png", "summary.json"]:
        assert (tmp_path / "paper" / f).stat().st_size > 0, f
    summary = json.loads((tmp_path / "paper" / "summary.json").read_text())
    assert all(r["locked"] for r in summary["steady_state"])
    assert (tmp_path / "paper" / "fig6_switching.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
