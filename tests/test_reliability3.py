"""Reliability, round three: each way the tool still broke, as a test.

Every test here failed on the code before its fix. Commands run in-process through
``cpg_mj.cli.main`` where they can, in a subprocess where the test is about the process
itself (signals, hangs, output printed by MuJoCo).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_line_error, run

import cpg_mj
from cpg_mj.robots import registry
from cpg_mj.robots.spec import ASSETS
from cpg_mj.util.errors import CpgMjError, ModelError, ParameterError

REPO = Path(__file__).resolve().parents[1]
QUAD_TOML = ASSETS / "robots" / "quadruped.toml"
TWO_MODES = ["--set", 'modes=["walk", "trot"]']
"""Two modes for the evaluations that only have to run through (the run folder of all 8:
tests/test_evaluate.py)."""


def cli(*args, timeout=300, **kw):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "cpg_mj", *map(str, args)], check=False, capture_output=True,
                          text=True, timeout=timeout, env=env, **kw)


def quad_description(tmp_path: Path, name: str, model: str | None = None, extra: str = "",
                     replace: dict | None = None) -> Path:
    """Our quadruped's description under another name (model path made absolute)."""
    text = QUAD_TOML.read_text()
    text = re.sub(r'(?m)^name = ".*"$', f'name = "{name}"', text)
    text = text.replace('model = "../quadruped/scene.xml"',
                        f'model = "{model or (ASSETS / "quadruped" / "scene.xml")}"')
    for a, b in (replace or {}).items():
        text = text.replace(a, b)
    p = tmp_path / f"{name}.toml"
    p.write_text(text + extra)
    return p


# ------------------------------------------------------------------ 1. builders are names
def test_description_builder_never_imports_code(tmp_path):
    evil = tmp_path / "evil.py"
    evil.write_text(f'open({str(tmp_path / "PWNED")!r}, "w").write("ran")\n')
    desc = quad_description(tmp_path, "evil", model=str(evil), replace={'torso = "torso"':
                            'builder = "runpy:run_path"\ntorso = "torso"'})
    r = cli("robots", desc)
    assert r.returncode == 2, r
    one_line_error(r.stderr)
    assert "unknown builder" in r.stderr
    assert not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("ref", ["os:system", "os:remove", "this:x", "cpg_mj.robots.dmc:dmc_quadruped_spec"])
def test_description_builder_module_function_refused(tmp_path, ref):
    desc = quad_description(tmp_path, "b", replace={'torso = "torso"': f'builder = "{ref}"\ntorso = "torso"'})
    before = set(sys.modules)
    with pytest.raises(ModelError, match="unknown builder") as e:
        registry.load_description(desc)
    assert "\n" not in str(e.value)
    assert "this" not in set(sys.modules) - before


def test_registered_builder_by_name_and_builder_that_raises(tmp_path):
    import mujoco

    calls = []

    def build(path):
        calls.append(path)
        return mujoco.MjSpec.from_file(str(path))

    def broken(path):
        raise KeyError("boom")

    cpg_mj.register_builder("test-plain", build)
    cpg_mj.register_builder("test-broken", broken)
    desc = quad_description(tmp_path, "built", replace={'torso = "torso"': 'builder = "test-plain"\ntorso = "torso"'})
    robot = registry.load_description(desc)
    assert calls and robot.name == "built"
    bad = quad_description(tmp_path, "broken", replace={'torso = "torso"': 'builder = "test-broken"\ntorso = "torso"'})
    with pytest.raises(ModelError, match="builder 'test-broken' failed: KeyError") as e:
        registry.load_description(bad)
    assert "\n" not in str(e.value)
    with pytest.raises(ParameterError):
        cpg_mj.register_builder("dmc-quadruped", build)  # a shipped name cannot be taken
    with pytest.raises(ParameterError):
        cpg_mj.register_builder("a:b", build)


def test_shipped_dmc_description_names_its_builder():
    text = (ASSETS / "robots" / "dmc-quadruped.toml").read_text()
    assert 'builder = "dmc-quadruped"' in text and ":" not in re.search(r'builder = "(.*)"', text).group(1)


@pytest.mark.parametrize("inner", ["../os.py", "/etc/passwd", "x/../../os.py"])
def test_package_model_path_cannot_climb_out(tmp_path, inner):
    desc = quad_description(tmp_path, "climb", model=f"package:mujoco/{inner}")
    with pytest.raises(ModelError, match="inside the package must be relative"):
        registry.load_description(desc)


def test_package_model_symlink_out_of_package_refused(tmp_path):
    import importlib.util
    pkg = tmp_path / "site" / "cpgmj_fakepkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "scene.xml").symlink_to(ASSETS / "quadruped" / "scene.xml")
    sys.path.insert(0, str(tmp_path / "site"))
    try:
        importlib.invalidate_caches()
        desc = quad_description(tmp_path, "link", model="package:cpgmj_fakepkg/scene.xml")
        with pytest.raises(ModelError, match="outside package"):
            registry.load_description(desc)
        assert "cpgmj_fakepkg" not in sys.modules
    finally:
        sys.path.remove(str(tmp_path / "site"))


def test_package_model_dotted_name_refused(tmp_path):
    desc = quad_description(tmp_path, "dotted", model="package:cpg_mj.robots/x.xml")
    with pytest.raises(ModelError, match="not a top-level package name"):
        registry.load_description(desc)


# ------------------------------------------------------------- 2. registry names are taken
def test_description_cannot_take_a_registry_name_file_first(tmp_path):
    desc = quad_description(tmp_path, "go2")
    r = cli("robots", desc)
    assert r.returncode == 2 and "registered robot's name" in one_line_error(r.stderr)


def test_description_cannot_take_a_registry_name_registry_first(tmp_path):
    registry.get_robot("quadruped")
    desc = quad_description(tmp_path, "quadruped")
    with pytest.raises(ModelError, match="registered robot's name"):
        registry.load_description(desc)
    assert registry.get_robot("quadruped").description.resolve() == QUAD_TOML.resolve()


# -------------------------------------------------------------- 13. MuJoCo's warning flood
def test_mujoco_warnings_silenced_during_derivation(tmp_path):
    desc = quad_description(tmp_path, "tq", extra="\n[servo]\ntorque_limit = { hip = 1e30, knee = 1e30 }\n")
    r = cli("robots", desc)
    assert r.returncode == 2
    one_line_error(r.stderr)
    assert r.stdout == ""


# ---------------------------------------------------------------- 14. unnamed actuators
def test_model_with_unnamed_actuators_evaluates(tmp_path, capsys):
    folder = tmp_path / "model"
    folder.mkdir()
    shutil.copy(ASSETS / "quadruped" / "scene.xml", folder)
    xml = (ASSETS / "quadruped" / "robot.xml").read_text()
    stripped, n = re.subn(r'(<(?:position|motor))\s+name="[^"]*"', r"\1", xml)
    assert n == 12
    (folder / "robot.xml").write_text(stripped)
    desc = quad_description(tmp_path, "unnamed-motors", model=str(folder / "scene.xml"))
    rc, out, err = run(capsys, "evaluate", "--robot", desc, "--seconds", "3", "--seeds", "1", *TWO_MODES,
                       "--no-video", "--quiet", "--out", tmp_path / "run")
    assert rc == 0, err
    assert "selected:" in out
    robot = registry.get_robot(desc)
    assert all(a.startswith("cpgmj_") for a in robot.hip_actuators)


def test_unnamed_knee_body_is_a_clear_error(tmp_path):
    folder = tmp_path / "model"
    folder.mkdir()
    shutil.copy(ASSETS / "quadruped" / "scene.xml", folder)
    xml = (ASSETS / "quadruped" / "robot.xml").read_text()
    m = re.search(r'<body name="([^"]*)"[^>]*>\s*<joint[^>]*name="knee_LF"', xml)
    assert m, "the knee_LF joint's body"
    xml = re.sub(r'<exclude[^>]*"{}"[^>]*/>'.format(m.group(1)), "", xml)
    (folder / "robot.xml").write_text(xml.replace(f'<body name="{m.group(1)}"', "<body", 1))
    desc = quad_description(tmp_path, "unnamed-body", model=str(folder / "scene.xml"),
                            replace={'touch = "touch_LF"\n': ""})
    with pytest.raises(ModelError, match="has no name") as e:
        registry.load_description(desc)
    assert "\n" not in str(e.value)


# ------------------------------------------------------------- 3. drive/transitions --out
TRANSITIONS = ["transitions", "--modes", "trot,walk", "--seeds", "1", "--phases", "1", "--before", "2",
               "--after", "4", "--quiet"]


def test_transitions_out_refuses_a_folder_of_user_files(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.txt").write_text("notes")
    rc, out, err = run(capsys, *TRANSITIONS, "--out", mine)
    assert rc == 2 and "holds no manifest.json" in one_line_error(err)
    assert (mine / "summary.txt").read_text() == "notes"


def test_transitions_rerun_replaces_only_its_files_and_writes_a_manifest(tmp_path, capsys):
    import json
    out = tmp_path / "tr"
    rc, _, err = run(capsys, *TRANSITIONS, "--out", out)
    assert rc == 0, err
    man = json.loads((out / "manifest.json").read_text())
    assert man["kind"] == "transitions" and man["status"] == "complete"
    assert set(man["files"]) == {"heatmap_relock.png", "heatmap_tilt.png", "heatmap_falls.png", "transitions.csv",
                                 "runs.csv", "summary.txt", "transitions.json"}
    (out / "extra.txt").write_text("mine")
    rc, _, err = run(capsys, *TRANSITIONS, "--out", out)
    assert rc == 0, err
    assert (out / "extra.txt").read_text() == "mine"
    assert "extra.txt" not in json.loads((out / "manifest.json").read_text())["files"]
    # a transitions folder is not a drive or evaluate folder
    rc, _, err = run(capsys, "evaluate", "--seconds", "3", "--seeds", "1", "--no-video", "--quiet", "--out", out)
    assert rc == 2 and "not a evaluate run" in one_line_error(err).replace("an evaluate", "a evaluate")


def test_drive_out_refuses_a_folder_of_user_files(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "drive.json").write_text("{}")
    trans = tmp_path / "t.json"
    trans.write_text('{"pairs": [], "settings": {"blend_cycles": 1}}')
    rc, out, err = run(capsys, "drive", "--transitions", trans, "--out", mine, "--no-video", "--seeds", "1")
    assert rc == 2 and "manifest.json" in one_line_error(err)
    assert (mine / "drive.json").read_text() == "{}"


# --------------------------------------------------------------- 4. single-file --out
def test_signals_out_refuses_a_users_file(tmp_path, capsys):
    notes = tmp_path / "notes.md"
    notes.write_text("# my notes")
    rc, _, err = run(capsys, "signals", "--schedule", "0:walk", "--steps", "10", "--out", notes)
    assert rc == 2 and "not a file this tool wrote" in one_line_error(err)
    assert notes.read_text() == "# my notes"
    npz = tmp_path / "s.npz"
    assert run(capsys, "signals", "--schedule", "0:walk", "--steps", "10", "--out", npz)[0] == 0
    assert run(capsys, "signals", "--schedule", "0:walk", "--steps", "12", "--out", npz)[0] == 0  # ours: replaced
    assert np.load(npz)["t"].shape[0] == 12
    other = tmp_path / "other.npz"
    np.savez(other, weights=np.zeros(3))
    rc, _, err = run(capsys, "signals", "--schedule", "0:walk", "--steps", "10", "--out", other)
    assert rc == 2 and set(np.load(other)) == {"weights"}


def test_simulate_out_refuses_a_users_file_and_a_signals_file(tmp_path, capsys):
    notes = tmp_path / "notes.md"
    notes.write_text("# my notes")
    rc, _, err = run(capsys, "simulate", "--mode", "walk", "--seconds", "3", "--out", notes)
    assert rc == 2 and notes.read_text() == "# my notes"
    sig = tmp_path / "s.npz"
    assert run(capsys, "signals", "--schedule", "0:walk", "--steps", "10", "--out", sig)[0] == 0
    before = sig.read_bytes()
    rc, _, err = run(capsys, "simulate", "--mode", "walk", "--seconds", "3", "--out", sig)
    assert rc == 2 and sig.read_bytes() == before


# -------------------------------------------------------- 5. one run per folder at a time
def test_second_run_into_a_locked_folder_is_refused(tmp_path, capsys):
    from cpg_mj.output.runfolder import RunLock
    out = tmp_path / "run"
    out.mkdir()
    with RunLock(out):
        rc, _, err = run(capsys, "evaluate", "--seconds", "3", "--seeds", "1", "--no-video", "--quiet",
                         "--out", out)
        assert rc == 2 and "being written by another cpg-mj run" in one_line_error(err)
        with pytest.raises(CpgMjError, match="being written"):
            with RunLock(out):
                pass
    assert not (out / ".cpg-mj.lock").exists()
    rc, _, err = run(capsys, "evaluate", "--seconds", "3", "--seeds", "1", *TWO_MODES, "--no-video", "--quiet",
                     "--out", out)
    assert rc == 0, err


def test_lock_of_a_killed_run_does_not_block(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    code = ("import os, sys; from cpg_mj.output.runfolder import RunLock; "
            f"RunLock({str(out)!r}).__enter__(); os._exit(0)")
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert (out / ".cpg-mj.lock").exists()  # left behind, but no longer held
    from cpg_mj.output.runfolder import RunLock, check_run_dir
    assert check_run_dir(out, "evaluate") is None
    with RunLock(out):
        pass


def test_manifest_missing_a_planned_file_is_not_complete(tmp_path):
    from cpg_mj.output.runfolder import completion
    (tmp_path / "a.txt").write_text("a")
    done = completion(tmp_path, ["a.txt", "recordings/walk_seed0.npz"])
    assert done["status"] == "incomplete" and done["missing"] == ["recordings/walk_seed0.npz"]
    assert completion(tmp_path, ["a.txt"])["status"] == "complete"


# ----------------------------------------------------- 7. SIGINT while the cluster starts
@pytest.mark.xdist_group("local-dask-cluster")  # one local Dask cluster at a time (see conftest.py)
def test_sigint_while_the_sweep_cluster_starts_stops_it(tmp_path):
    import json
    grid = tmp_path / "g.toml"
    grid.write_text("[fixed]\nseconds = 3.0\nseeds = 1\n[sweep]\nfrequency_hz = [1.5, 1.75, 2.0, 2.25, 2.5, 2.75]\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cpg_mj", "sweep", "--grid", str(grid), "--out", str(out),
                             "--workers", "1", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        deadline = time.time() + 60
        while not (out / "sweep.json").is_file():  # written just before the cluster starts
            assert proc.poll() is None and time.time() < deadline
            time.sleep(0.01)
        time.sleep(0.05)
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "sweep interrupted" in err and "Traceback" not in err
    man = json.loads((out / "sweep.json").read_text())
    assert man["status"] == "interrupted" and man["computed"] < 6


# ------------------------------------------------------------------ 8. memory up front
@pytest.mark.parametrize("argv", [
    ["evaluate", "--seeds", "30", "--seconds", "3600", "--no-video", "--quiet"],
    ["simulate", "--mode", "walk", "--seconds", "3600"],
])
def test_memory_estimate_refuses_before_any_run(tmp_path, capsys, argv, monkeypatch):
    from cpg_mj.sim import memory
    if argv[0] == "simulate":  # one hour of one run is small: make the machine small instead
        monkeypatch.setattr(memory, "machine_memory", lambda: 100_000_000)
    out = ["--out", tmp_path / ("x.npz" if argv[0] == "simulate" else "run")]
    t0 = time.time()
    rc, _, err = run(capsys, *argv, *out)
    assert rc == 2
    line = one_line_error(err)
    assert re.search(r"need about [0-9.]+ GB of memory", line)
    assert time.time() - t0 < 5
    assert not (tmp_path / "x.npz").exists() and not (tmp_path / "run").exists()


def test_memory_estimate_matches_a_recording():
    from cpg_mj.sim.memory import bytes_per_step
    rec = cpg_mj.simulate(seconds=3)[0]
    per_step = sum(np.asarray(v).nbytes for v in rec.values()
                   if np.ndim(v) >= 1 and np.shape(v)[0] == len(rec["t"])) / len(rec["t"])
    assert bytes_per_step(registry.get_robot("quadruped").load_model()) == per_step


def test_sweep_point_memory_checked_when_the_grid_is_read(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text("[fixed]\nseconds = 3600.0\n[sweep]\nseeds = [1, 30]\n")
    rc, _, err = run(capsys, "sweep", "--grid", grid, "--out", tmp_path / "sw")
    assert rc == 2 and "point 2 of 2" in one_line_error(err) and "GB of memory" in err
    assert not (tmp_path / "sw").exists()


# ------------------------------------------------------------- 9. bounded input readers
def _fifo(tmp_path, name):
    p = tmp_path / name
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("flag,name", [("--config", "c.toml"), ("--robot", "r.toml"),
                                       ("--constraints", "k.toml"), ("--weights", "w.toml")])
def test_fifo_input_refused_at_once(tmp_path, flag, name, forked_cli):
    fifo = _fifo(tmp_path, name)
    # a process per case (forked from one that imported cpg_mj, see conftest.py): a hang is its own
    r = forked_cli.run("evaluate", flag, fifo, "--seconds", "3", "--seeds", "1", "--no-video", "--quiet",
                       "--out", tmp_path / "run", timeout=60)
    assert r.returncode == 2, r
    assert "not a regular file" in one_line_error(r.stderr)


def test_fifo_grid_and_transitions_refused_at_once(tmp_path, forked_cli):
    r = forked_cli.run("sweep", "--grid", _fifo(tmp_path, "g.toml"), "--out", tmp_path / "sw", timeout=60)
    assert r.returncode == 2 and "not a regular file" in one_line_error(r.stderr)
    r = forked_cli.run("drive", "--transitions", _fifo(tmp_path, "t.json"), "--out", tmp_path / "dr", timeout=60)
    assert r.returncode == 2 and "not a regular file" in one_line_error(r.stderr)


def test_description_symlinked_to_dev_zero_or_huge_refused(tmp_path):
    z = tmp_path / "zero.toml"
    z.symlink_to("/dev/zero")
    with pytest.raises(ModelError, match="not a regular file"):
        registry.load_description(z)
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.write(QUAD_TOML.read_bytes())
        f.write(b"# " + b"x" * (30 << 20) + b"\n")
    t0 = time.time()
    with pytest.raises(ModelError, match="larger than"):
        registry.load_description(big)
    assert time.time() - t0 < 2


def test_scores_json_read_back_is_bounded(tmp_path):
    from cpg_mj.studies import report
    from cpg_mj.util import io
    (tmp_path / "manifest.json").write_text('{"tool": "cpg-mj", "status": "complete", "files": {}}')
    (tmp_path / "scores.json").symlink_to("/dev/zero")
    with pytest.raises(CpgMjError, match="not a regular file"):
        report.read_run(tmp_path)
    assert io.MAX_JSON_BYTES < (1 << 30)


# ---------------------------------------------------------- 11. one line, never a traceback
def test_nul_in_a_config_path_is_one_line(tmp_path, capsys):
    c = tmp_path / "c.toml"
    c.write_text('robot = "x\\u0000.toml"\n')
    rc, _, err = run(capsys, "evaluate", "--config", c, "--seconds", "3", "--out", tmp_path / "r")
    assert rc == 2 and "NUL" in one_line_error(err)
    g = tmp_path / "g.toml"
    g.write_text('[fixed]\nseconds = 3.0\n[sweep]\nrobot = ["x\\u0000.toml", "quadruped"]\n')
    rc, _, err = run(capsys, "sweep", "--grid", g, "--out", tmp_path / "s")
    assert rc == 2 and "NUL" in one_line_error(err)


@pytest.mark.parametrize("doc", ['{"pairs": 5}', "[1, 2]", '{"pairs": [{"from": "walk"}]}',
                                 '{"pairs": [{"from": "walk", "to": "trot", "style": "instant", "safe": "no", '
                                 '"control": false}]}'])
def test_drive_with_a_malformed_transitions_file_is_one_line(tmp_path, capsys, doc):
    t = tmp_path / "t.json"
    t.write_text(doc)
    rc, _, err = run(capsys, "drive", "--transitions", t, "--out", tmp_path / "d")
    assert rc == 2
    one_line_error(err)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("call", [
    lambda: cpg_mj.evaluate(config="x"),
    lambda: cpg_mj.make_config(config=3),
    lambda: cpg_mj.write_run(None, "unused-folder"),
    lambda: cpg_mj.simulate(nthread="x"),
    lambda: cpg_mj.simulate(nthread=-5),
    lambda: cpg_mj.evaluate(nthread=True),
    lambda: cpg_mj.simulate(config="x"),
    lambda: cpg_mj.run_network(cpg_mj.CPGParams(), cpg_mj.parse_schedule("0:walk"), 10**12),
    lambda: cpg_mj.run_network("p", cpg_mj.parse_schedule("0:walk"), 10),
    lambda: cpg_mj.run_network(cpg_mj.CPGParams(), "0:walk", 10),
    lambda: cpg_mj.simulate(seeds=[2**63]),
    lambda: cpg_mj.simulate(seeds=[-1]),
    lambda: cpg_mj.simulate(seeds=[]),
])
def test_api_misuse_is_a_one_line_parameter_error(call):
    with pytest.raises(ParameterError) as e:
        call()
    assert "\n" not in str(e.value)
    assert not Path("unused-folder").exists()


# -------------------------------------------------------------- 12. nothing silently accepted
def test_transitions_file_safe_must_be_a_boolean(tmp_path):
    from cpg_mj.studies import drive_inputs
    from cpg_mj.studies.drive import DriveError
    pair = {"style": "instant", "from": "walk", "to": "trot", "control": False, "safe": "no"}
    t = tmp_path / "t.json"
    t.write_text(__import__("json").dumps({"pairs": [pair]}))
    with pytest.raises(DriveError, match="safe must be true or false"):
        drive_inputs.safe_pairs(t, "instant", DriveError)
    pair["safe"] = True
    t.write_text(__import__("json").dumps({"pairs": [pair]}))
    assert drive_inputs.safe_pairs(t) == {("walk", "trot")}


@pytest.mark.parametrize("command", ["transitions", "drive"])
def test_empty_modes_is_refused_not_all_modes(tmp_path, capsys, command):
    rc, _, err = run(capsys, command, "--modes", "", "--out", tmp_path / "o")
    assert rc == 2 and "unknown mode ''" in one_line_error(err)


def test_repeated_scenario_weights_refused():
    from cpg_mj.selection.config import EvalConfig
    with pytest.raises(ParameterError, match="more than once"):
        EvalConfig(scenarios=["push"], scenario_weights=[["push", 1.0], ["push", 2.0]])


def test_absurd_foot_pos_refused(tmp_path):
    desc = quad_description(tmp_path, "far-foot", replace={'touch = "touch_LF"': 'touch = "touch_LF"\nfoot_pos = [0, 0, -1e30]'})
    with pytest.raises(ModelError, match="foot_pos"):
        registry.load_description(desc)


def test_robot_cache_follows_the_model_file(tmp_path):
    folder = tmp_path / "model"
    folder.mkdir()
    shutil.copy(ASSETS / "quadruped" / "scene.xml", folder)
    shutil.copy(ASSETS / "quadruped" / "robot.xml", folder)
    desc = quad_description(tmp_path, "edited-model", model=str(folder / "scene.xml"))
    a = registry.load_description(desc)
    assert registry.load_description(desc) is a  # unchanged: cached
    xml = (folder / "robot.xml").read_text()
    (folder / "robot.xml").write_text(xml.replace('mass="0.3"', 'mass="0.4"', 1))
    b = registry.get_robot(str(desc))
    assert b is not a and registry.load_description(desc) is b
    assert b.provenance["derived"]["mass"] > a.provenance["derived"]["mass"]
