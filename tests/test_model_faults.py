"""Broken robot and scene models: every fault is a one-line ModelError naming file and element.

Each test copies ``assets/quadruped/{scene,robot}.xml`` into ``tmp_path``, breaks the copy
in one way, and loads it through ``dataclasses.replace(get_robot("quadruped"),
xml_path=<copy>)``. MuJoCo itself is quiet about several of these: a timestep of
0 or below compiles, and an inverted range compiles with the limit silently dropped; the
``test_mujoco_*`` tests pin that behaviour down, so they fail (and tell us the guard may be
redundant) if MuJoCo ever starts refusing them itself.
"""

import dataclasses
import math

import mujoco
import pytest
from reference_robots import QUADRUPED

from cpg_mj.robots.registry import get_robot
from cpg_mj.robots.spec import MAX_TIMESTEP_S, QUADRUPED_SCENE
from cpg_mj.util.errors import ModelError

ASSETS = QUADRUPED_SCENE.parent


def broken_copy(tmp_path, scene=lambda s: s, robot=lambda r: r):
    """Copy our quadruped's scene and robot files, edited; return the scene path."""
    s_text = (ASSETS / "scene.xml").read_text()
    r_text = (ASSETS / "robot.xml").read_text()
    s_new, r_new = scene(s_text), robot(r_text)
    (tmp_path / "scene.xml").write_text(s_new)
    (tmp_path / "robot.xml").write_text(r_new)
    return tmp_path / "scene.xml"


def replace_once(old, new):
    def edit(text):
        assert text.count(old) >= 1, f"{old!r} is not in the model any more: update the test"
        return text.replace(old, new, 1)

    return edit


def spec_for(path, **changes):
    # the Python spec of our quadruped (its description file derives the same spec)
    return dataclasses.replace(QUADRUPED, xml_path=path, **changes)


def load_error(spec) -> str:
    with pytest.raises(ModelError) as e:
        spec.load_model()
    msg = str(e.value)
    assert "\n" not in msg and msg.strip() == msg, msg
    return msg


def test_unbroken_copy_loads(tmp_path):
    """The copies themselves are fine, so each failure below is the edit's doing."""
    model = spec_for(broken_copy(tmp_path)).load_model()
    assert model.nu == 12 and model.opt.timestep == pytest.approx(0.002)


# ------------------------------------------------------------------------ files and XML
def test_malformed_included_robot_file_names_that_file_and_line(tmp_path):
    path = broken_copy(tmp_path, robot=replace_once("</worldbody>", "</worldbdy>"))
    msg = load_error(spec_for(path))
    # MuJoCo's own text names only the scene's <include>; ours names the broken file.
    assert str(tmp_path / "robot.xml") in msg
    assert "not well-formed" in msg and "mismatched tag" in msg
    assert "line " in msg
    assert str(path) in msg


def test_malformed_scene_file(tmp_path):
    path = broken_copy(tmp_path, scene=replace_once("<statistic", "<statistic <"))
    msg = load_error(spec_for(path))
    assert str(path) in msg and "not well-formed" in msg and "line 4" in msg


def test_unterminated_file(tmp_path):
    path = broken_copy(tmp_path, robot=lambda r: r[: len(r) // 2])
    msg = load_error(spec_for(path))
    assert str(tmp_path / "robot.xml") in msg and "not well-formed" in msg


def test_missing_include(tmp_path):
    path = broken_copy(tmp_path, scene=replace_once('file="robot.xml"', 'file="legs.xml"'))
    msg = load_error(spec_for(path))
    assert "'legs.xml'" in msg and "does not exist" in msg
    assert f"{path} line 2" in msg


def test_actuator_whose_joint_does_not_exist(tmp_path):
    path = broken_copy(tmp_path, robot=replace_once('joint="knee_RH"', 'joint="knee_XX"'))
    msg = load_error(spec_for(path))
    assert str(path) in msg and "does not compile" in msg
    assert "knee_XX" in msg  # the missing joint
    # ... and the element that names it, with the file and line it is in
    assert "position 'knee_RH' is at" in msg and str(tmp_path / "robot.xml") in msg


def test_sensor_on_a_missing_site(tmp_path):
    path = broken_copy(tmp_path, robot=replace_once('site="foot_RH"', 'site="foot_XX"'))
    msg = load_error(spec_for(path))
    assert "foot_XX" in msg and "touch_RH" in msg and str(tmp_path / "robot.xml") in msg


def test_missing_model_file(tmp_path):
    msg = load_error(spec_for(tmp_path / "nothing.xml"))
    assert str(tmp_path / "nothing.xml") in msg and "does not exist" in msg


# ------------------------------------------------- the spec names what the file lacks
@pytest.mark.parametrize(
    "change, element, field",
    [
        ({"hip_joints": ("hip_LF", "hip_RF", "hip_LH", "hip_XX")}, "joint 'hip_XX'", "hip_joints[3]"),
        ({"knee_joints": ("knee_XX", "knee_RF", "knee_LH", "knee_RH")}, "joint 'knee_XX'", "knee_joints[0]"),
        ({"hip_actuators": ("hip_LF", "hip_nope", "hip_LH", "hip_RH")}, "actuator 'hip_nope'", "hip_actuators[1]"),
        ({"knee_actuators": ("knee_LF", "knee_RF", "knee_nope", "knee_RH")}, "actuator 'knee_nope'",
         "knee_actuators[2]"),
        ({"other_neutral": (("abduction_LF", 0.0), ("abduction_RF", 0.0), ("abduction_LH", 0.0),
                            ("abduction_XX", 0.0))}, "actuator 'abduction_XX'", "other_neutral[3]"),
        ({"torso_body": "trunk"}, "body 'trunk'", "torso_body[0]"),
        ({"foot_sensors": ("touch_LF", "touch_RF", "touch_XX", "touch_RH")}, "sensor 'touch_XX'", "foot_sensors[2]"),
        ({"camera": "overhead"}, "camera 'overhead'", "camera[0]"),
        ({"home_key": "crouch"}, "key 'crouch'", "home_key[0]"),
    ],
)
def test_spec_naming_a_missing_element(tmp_path, change, element, field):
    path = broken_copy(tmp_path)  # an intact copy: the spec is what is wrong
    msg = load_error(spec_for(path, **change))
    assert str(path) in msg
    assert f"no {element}" in msg and field in msg


def test_spec_elements_missing_from_a_broken_copy(tmp_path):
    """The file lost a sensor the (unchanged) spec needs."""
    path = broken_copy(tmp_path, robot=replace_once('<touch name="touch_LH"', '<touch name="touch_lh"'))
    msg = load_error(spec_for(path))
    assert "no sensor 'touch_LH'" in msg and str(path) in msg


# --------------------------------------------------------------------- inverted ranges
@pytest.mark.parametrize(
    "old, new, what",
    [
        ('range="-0.5 0.5"', 'range="0.5 -0.5"', "joint 'abduction_LF' has an inverted range [0.5, -0.5]"),
        ('ctrlrange="-2.6 -1.0"', 'ctrlrange="-1.0 -2.6"', "actuator 'knee_LF' has an inverted ctrlrange [-1, -2.6]"),
        ('forcerange="-35 35"', 'forcerange="35 -35"', "actuator 'knee_LF' has an inverted forcerange [35, -35]"),
    ],
)
def test_inverted_range_is_refused_with_its_file_and_line(tmp_path, old, new, what):
    path = broken_copy(tmp_path, robot=replace_once(old, new))
    msg = load_error(spec_for(path))
    assert what in msg and "lo > hi" in msg
    text = (tmp_path / "robot.xml").read_text().splitlines()
    line = next(i for i, t in enumerate(text, 1) if new in t)
    assert f"{tmp_path / 'robot.xml'} line {line}" in msg


def test_mujoco_compiles_an_inverted_range_and_drops_the_limit(tmp_path):
    """Why the guard exists: MuJoCo says nothing and the joint/actuator becomes unlimited."""
    path = broken_copy(tmp_path, robot=replace_once('range="-0.5 0.5"', 'range="0.5 -0.5"'))
    model = mujoco.MjModel.from_xml_path(str(path))
    j = model.joint("abduction_LF").id
    assert list(model.jnt_range[j]) == [0.5, -0.5]
    assert not model.jnt_limited[j]


def test_inverted_range_in_a_compiled_model_is_refused_by_bind():
    robot = get_robot("quadruped")
    model = robot.load_model()
    a = model.actuator("hip_RF").id
    model.actuator_ctrlrange[a] = model.actuator_ctrlrange[a][::-1].copy()
    with pytest.raises(ModelError, match=r"actuator 'hip_RF' has an inverted ctrlrange"):
        robot.bind(model)


# --------------------------------------------------------------------------- timestep
@pytest.mark.parametrize("value, why", [
    ("0", "must be > 0"), ("-0.002", "must be > 0"), ("0.2", "far too large"), ("1", "far too large"),
    (repr(MAX_TIMESTEP_S * 1.01), "far too large"),
])
def test_bad_timestep_is_refused_when_loading(tmp_path, value, why):
    path = broken_copy(tmp_path, robot=replace_once('timestep="0.002"', f'timestep="{value}"'))
    msg = load_error(spec_for(path))
    assert "timestep" in msg and why in msg
    assert f"{tmp_path / 'robot.xml'} line 14" in msg  # where <option timestep> is


def test_timestep_at_the_limit_loads(tmp_path):
    path = broken_copy(tmp_path, robot=replace_once('timestep="0.002"', f'timestep="{MAX_TIMESTEP_S!r}"'))
    assert spec_for(path).load_model().opt.timestep == MAX_TIMESTEP_S


@pytest.mark.parametrize("value", ["0", "-0.002"])
def test_mujoco_compiles_a_zero_or_negative_timestep(tmp_path, value):
    path = broken_copy(tmp_path, robot=replace_once('timestep="0.002"', f'timestep="{value}"'))
    assert mujoco.MjModel.from_xml_path(str(path)).opt.timestep == float(value)


@pytest.mark.parametrize("ts", [0.0, -0.001, 0.5, math.inf, math.nan])
def test_bad_timestep_in_a_compiled_model_is_refused_by_bind(ts):
    robot = get_robot("quadruped")
    model = robot.load_model()
    model.opt.timestep = ts
    with pytest.raises(ModelError, match="timestep"):
        robot.bind(model)
