"""Rendering: without a working OpenGL backend everything but the videos still works, and
rendering never changes a simulation.

Broken backends tried, each in a subprocess with no DISPLAY:

* ``MUJOCO_GL=osmesa``: no libOSMesa here (whether a bare ``import mujoco`` then fails
  depends on the PyOpenGL release, so nothing here asserts it);
* ``MUJOCO_GL=glx``: imports, but no X display to render on;
* ``MUJOCO_GL=bogus``: an invalid value.

cpg_mj guards MuJoCo's backend import (cpg_mj.util.glguard), so ``import cpg_mj`` and then
``import mujoco`` work under all three, and ``cpg-mj evaluate`` writes everything except
videos, saying so in one line with the fix.
"""

import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from cpg_mj.network.modes import NAMED_MODES
from cpg_mj.output import render
from cpg_mj.robots.registry import get_robot
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies import report

BROKEN = ["osmesa", "glx", "bogus"]
MODES = ["walk", "trot"]


def env_for(backend):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env["MUJOCO_GL"] = backend
    return env


def py(code, backend, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env_for(backend),
                          cwd=cwd, timeout=timeout)


def cli(args, backend, cwd, timeout=300):
    return subprocess.run([sys.executable, "-m", "cpg_mj", *args], capture_output=True, text=True,
                          env=env_for(backend), cwd=cwd, timeout=timeout)


def test_the_guard_turns_any_backend_failure_into_an_import_error(tmp_path):
    """What the guard is for, shown on a backend module of our own that fails the way
    PyOpenGL releases have (an AttributeError at import), so the test does not depend
    on which release the package index serves."""
    (tmp_path / "fake_gl_backend.py").write_text("raise AttributeError('no libOSMesa')\n")
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from cpg_mj.util import glguard\n"
        "glguard.GL_MODULES = ('fake_gl_backend',)\n"
        "try:\n"
        "    import fake_gl_backend\n"
        "except ImportError as e:\n"
        "    print('ImportError:', e)\n"
        "print(glguard.IMPORT_ERROR)\n"
        "try:\n"
        "    import fake_gl_backend\n"
        "except ImportError:\n"
        "    print('again ImportError')\n"
    ) % str(tmp_path)
    res = py(code, "egl")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("ImportError: MuJoCo's OpenGL backend failed to load: AttributeError: no libOSMesa")
    assert lines[1] == "AttributeError: no libOSMesa"
    assert lines[2] == "again ImportError"
    # and without the guard the same module breaks the import outright
    res = py("import sys; sys.path.insert(0, %r)\nimport fake_gl_backend\n" % str(tmp_path), "egl")
    assert res.returncode != 0 and "AttributeError: no libOSMesa" in res.stderr


@pytest.mark.parametrize("backend", BROKEN)
def test_import_cpg_mj_and_physics_work(backend):
    code = (
        "import cpg_mj, mujoco\n"
        "from cpg_mj.robots.registry import get_robot\n"
        "r = get_robot('quadruped'); m = r.load_model(); d = mujoco.MjData(m); r.reset(m, d)\n"
        "mujoco.mj_step(m, d, 50)\n"
        "from cpg_mj.output import render\n"
        "p = render.gl_problem()\n"
        "print(round(d.time, 6)); print(p)\n"
    )
    res = py(code, backend)
    assert res.returncode == 0, res.stderr
    assert res.stderr == "", res.stderr  # no warnings from the failed backend either
    t, problem = res.stdout.splitlines()
    assert float(t) == pytest.approx(0.1)
    assert problem.startswith("offscreen rendering unavailable (MUJOCO_GL=" + backend)
    assert "apt-get install libegl1" in problem and "MUJOCO_GL=egl" in problem


@pytest.fixture(scope="module", params=BROKEN)
def fallback_run(request, tmp_path_factory):
    backend = request.param
    d = tmp_path_factory.mktemp(f"gl_{backend}")
    # two modes: what is missing without GL is the same for every mode (the 8-mode run
    # folder with videos: tests/test_evaluate.py)
    args = ["evaluate", "--seconds", "3", "--seeds", "1", "--set", f"modes={json.dumps(MODES)}",
            "--out", str(d / "run")]
    if backend == "bogus":
        args.append("--quiet")  # the line is said even when progress is off
    return backend, d / "run", cli(args, backend, d)


def test_evaluate_finishes_everything_but_videos(fallback_run):
    backend, out, res = fallback_run
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    said = [line for line in res.stderr.splitlines() if "rendering unavailable" in line]
    assert len(said) == 1, res.stderr
    line = said[0]
    assert line.startswith(f"cpg-mj: offscreen rendering unavailable (MUJOCO_GL={backend}")
    assert "install Mesa's EGL" in line and "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri" in line
    assert line.endswith("continuing without videos")
    if backend == "bogus":  # --quiet: that line is all there is on stderr, besides the slip measure's warning
        assert [x for x in res.stderr.splitlines() if not x.startswith("cpg-mj: warning: the feet slide")] == [line]
    assert "selected:" in res.stdout

    manifest = json.loads((out / report.MANIFEST).read_text())
    assert manifest["status"] == "complete_without_videos"  # asked for, not made: said, and why
    assert "contact_sheet.png" in manifest["missing"] and "videos/trot.mp4" in manifest["missing"]
    assert manifest["missing"]["videos/trot.mp4"].startswith("offscreen rendering unavailable")
    scores = report.read_run(out)  # every score, recording and plot is there
    assert scores["video"].startswith("offscreen rendering unavailable")
    names = [m["name"] for m in scores["modes"]]
    assert sorted(names) == sorted(MODES)
    assert (out / "scores.csv").is_file() and (out / "index.html").is_file()
    for n in names:
        for f in (f"plots/gait_{n}.png", f"plots/signals_{n}.png", f"recordings/{n}_seed0.npz"):
            assert (out / f).stat().st_size > 0, f
            assert f in manifest["files"]
    assert (out / "plots" / "scores.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert list(out.rglob("*.mp4")) == [] and not (out / "contact_sheet.png").exists()
    page = (out / "index.html").read_text()
    assert "No videos:" in page and "<video" not in page
    assert io_stale(out) == []


def io_stale(folder):
    from cpg_mj.util import io

    return io.stale_temporaries(folder)


def test_non_rendering_commands_work_under_osmesa(tmp_path):
    for args in (["modes", "--json"],
                 ["signals", "--schedule", "0:walk", "--steps", "200", "--out", str(tmp_path / "s.npz")],
                 ["simulate", "--mode", "trot", "--seconds", "1", "--out", str(tmp_path / "r.npz")]):
        res = cli(args, "osmesa", tmp_path)
        assert res.returncode == 0, (args, res.stderr)
        assert res.stderr == "", res.stderr
    with np.load(tmp_path / "r.npz") as d:
        assert d["qpos"].shape[0] == 100 and np.isfinite(d["qpos"]).all()


# ---------------------------------------------------- rendering changes no simulation
def test_rendering_never_changes_the_simulated_state(tmp_path):
    cfg = SimConfig(seconds=1.5)
    before = simulate(cfg, [NAMED_MODES["walk"]], [3])[0]
    kept = copy.deepcopy(before)

    spec = get_robot("quadruped")
    model = spec.load_model()
    vis_before = (model.vis.quality.offsamples, model.vis.global_.offwidth, model.vis.global_.offheight)
    qpos0_before = model.qpos0.copy()
    cam = render.Camera(model, spec.camera, width=160, height=120)
    try:
        frames = [cam.frame(before["qpos"][k], "walk") for k in (0, 50, 149)]
        n = render.write_video(cam, before, tmp_path / "walk.mp4", "walk", fps=10)
    finally:
        cam.close()
    assert n == 16 and (tmp_path / "walk.mp4").stat().st_size > 0
    assert all(f.shape == (120, 160, 3) and f.std() > 1 for f in frames)
    assert not np.array_equal(frames[0], frames[2])  # the pose really changed what was drawn

    # the recording the frames came from is untouched
    for k, v in kept.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(before[k], v, equal_nan=True), k
        else:
            assert before[k] == v or (v != v and before[k] != before[k]), k
    # the model given to the camera is untouched (the camera renders a copy)
    assert (model.vis.quality.offsamples, model.vis.global_.offwidth, model.vis.global_.offheight) == vis_before
    assert np.array_equal(model.qpos0, qpos0_before)
    # and the same simulation after rendering gives the same arrays, bit for bit
    after = simulate(cfg, [NAMED_MODES["walk"]], [3])[0]
    for k, v in before.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(after[k], v, equal_nan=True), k
