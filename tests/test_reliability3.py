"""Reliability, round three: each way the tool still broke, as a test.

Every test here failed on the code before its fix. Commands run in-process through
``cpg_mj.cli.main`` where they can, in a subprocess where the test is about the process
itself (signals, hangs, output printed by MuJoCo).
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cpg_mj
from cpg_mj.cli import main
from cpg_mj.robots import registry
from cpg_mj.robots.spec import ASSETS
from cpg_mj.util.errors import ModelError, ParameterError

REPO = Path(__file__).resolve().parents[1]
QUAD_TOML = ASSETS / "robots" / "quadruped.toml"


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cpg-mj: error: ") and "Traceback" not in err, err
    return lines[0]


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
    rc, out, err = run(capsys, "evaluate", "--robot", desc, "--seconds", "3", "--seeds", "1", "--no-video",
                       "--quiet", "--out", tmp_path / "run")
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
