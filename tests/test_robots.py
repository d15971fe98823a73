"""Tests of cpg_mj.robots.spec and the models in assets/."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cpg_mj.robots.registry import REGISTRY, ROBOT_FILES, get_robot
from cpg_mj.robots.spec import LEGS, QUADRUPED_SCENE
from cpg_mj.util.errors import ModelError

NAMES = ["quadruped", "dmc-quadruped"]  # the robots whose models ship with cpg-mj or dm-control


@pytest.fixture(scope="module", params=NAMES)
def robot_model(request):
    robot = get_robot(request.param)
    return robot, robot.load_model()


def capture_warnings(fn):
    """Run fn with MuJoCo's warning callback collecting messages; returns (result, msgs)."""
    msgs = []
    mujoco.set_mju_user_warning(lambda m: msgs.append(m))
    try:
        out = fn()
    finally:
        mujoco.set_mju_user_warning(None)
    return out, msgs


def warning_counts(data):
    return [data.warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING)]


def test_one_registry_of_description_files():
    assert set(REGISTRY) == {"quadruped", "dmc-quadruped", "go1", "go2", "mini-cheetah", "spot"}
    assert all((ROBOT_FILES / f).is_file() for f in REGISTRY.values())
    for name in NAMES:
        assert get_robot(name).name == name


def test_unknown_robot_lists_valid_names():
    with pytest.raises(ModelError) as e:
        get_robot("nope")
    for name in NAMES:
        assert name in str(e.value)
    assert "nope" in str(e.value)


@pytest.mark.parametrize("name", NAMES)
def test_compiles_and_steps_without_warnings(name):
    robot = get_robot(name)
    model, msgs = capture_warnings(robot.load_model)
    assert msgs == []
    data = mujoco.MjData(model)
    _, msgs = capture_warnings(lambda: (robot.reset(model, data), mujoco.mj_step(model, data, 10)))
    assert msgs == []
    assert warning_counts(data) == [0] * mujoco.mjtWarning.mjNWARNING


def test_model_matches_spec(robot_model):
    robot, model = robot_model
    for field in ("hip_actuators", "knee_actuators"):
        for n in getattr(robot, field):
            assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) >= 0, n
    for n in robot.hip_joints + robot.knee_joints:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) >= 0, n
    for n in robot.foot_sensors:
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n)
        assert s >= 0 and model.sensor_type[s] == mujoco.mjtSensor.mjSENS_TOUCH, n
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.torso_body) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, robot.camera) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, robot.home_key) >= 0
    # Every actuator has a neutral ctrl inside its range.
    neutral = robot.neutral_ctrl()
    assert neutral.shape == (model.nu,)
    lo, hi = model.actuator_ctrlrange.T
    assert np.all(model.actuator_ctrllimited == 1)
    assert np.all((lo <= neutral) & (neutral <= hi))
    for n, v in robot.other_neutral:
        assert neutral[model.actuator(n).id] == v
    # The hip actuators drive the hip joints.
    for a, j in zip(robot.hip_actuators, robot.hip_joints):
        assert model.actuator_trnid[model.actuator(a).id, 0] == model.joint(j).id
    assert len(robot.hip_actuators) == len(LEGS) == 4


def test_our_quadruped_is_sized_like_a_small_robot_dog():
    robot = get_robot("quadruped")
    model = robot.load_model()
    torso = model.body(robot.torso_body).id
    assert 10.0 <= model.body_subtreemass[torso] <= 15.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    data = mujoco.MjData(model)
    robot.reset(model, data)
    feet = np.array([data.site(f"foot_{leg}").xpos for leg in LEGS])
    width = feet[0, 1] - feet[1, 1]
    assert 0.22 <= width <= 0.30
    # Knees behind the hips (Go1-like bent posture).
    for leg in LEGS:
        assert data.body(f"calf_{leg}").xpos[0] < data.body(f"thigh_{leg}").xpos[0]
    # Sensors the README promises.
    for n in ("imu_quat", "imu_gyro", "imu_accel"):
        assert model.sensor(n).id >= 0
    assert model.site("imu").bodyid == torso
    # Force limits like Go1 (about 24 Nm hip, 35 Nm knee).
    for leg in LEGS:
        assert model.actuator_forcerange[model.actuator(f"hip_{leg}").id, 1] == pytest.approx(24)
        assert model.actuator_forcerange[model.actuator(f"knee_{leg}").id, 1] == pytest.approx(35)


def test_visual_geoms_do_not_collide():
    model = get_robot("quadruped").load_model()
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.endswith("_visual"):
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0, name


@pytest.mark.parametrize("name", NAMES)
def test_stands_at_home(name):
    robot = get_robot(name)
    model = robot.load_model()
    data = mujoco.MjData(model)
    robot.reset(model, data)
    x0 = data.xpos[robot.layout.torso_id].copy()
    for _ in range(int(round(2.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
        assert warning_counts(data) == [0] * mujoco.mjtWarning.mjNWARNING
    assert robot.torso_upright(data) > 0.95
    h = robot.torso_height(data)
    assert abs(h - robot.standing_height) <= 0.1 * robot.standing_height
    drift = np.linalg.norm(data.xpos[robot.layout.torso_id][:2] - x0[:2])
    assert drift < 0.01
    assert np.all(robot.foot_contacts(data) > 0)
    assert np.all(np.isfinite(data.qpos))


def test_ctrl_shapes_and_neutral():
    robot = get_robot("quadruped")
    nu = robot.load_model().nu
    assert robot.ctrl(np.zeros(4), np.zeros(4)).shape == (nu,)
    np.testing.assert_array_equal(robot.ctrl(np.zeros(4), np.zeros(4)), robot.neutral_ctrl())
    out = robot.ctrl(np.zeros((3, 5, 4)), np.zeros((3, 5, 4)))
    assert out.shape == (3, 5, nu)
    out = robot.ctrl(np.zeros((6, 4)), np.zeros(4))  # broadcast
    assert out.shape == (6, nu)
    with pytest.raises(ValueError):
        robot.ctrl(np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("name", NAMES)
def test_ctrl_signs(name):
    robot = get_robot(name)
    model = robot.load_model()
    lay = robot.layout
    hip = np.array([0.1, 0.2, -0.1, 0.05])
    knee = np.array([0.2, 0.0, 0.1, 0.3])
    c = robot.ctrl(hip, knee)
    n = robot.neutral_ctrl()
    np.testing.assert_allclose(c[lay.hip_ids] - n[lay.hip_ids], np.asarray(robot.hip_sign) * hip)
    np.testing.assert_allclose(
        c[lay.knee_ids] - n[lay.knee_ids], np.asarray(robot.knee_sign) * knee
    )
    others = np.setdiff1d(np.arange(model.nu), np.concatenate([lay.hip_ids, lay.knee_ids]))
    np.testing.assert_array_equal(c[others], n[others])


def foot_positions(robot, model, data):
    """Feet (toe sites) in world coordinates, shape (4, 3)."""
    if robot.name == "quadruped":
        names = [f"foot_{leg}" for leg in LEGS]
    else:
        names = [f"toe_{leg}" for leg in ("front_left", "front_right", "back_left", "back_right")]
    return np.array([data.site(n).xpos for n in names])


@pytest.mark.parametrize("name", NAMES)
def test_positive_hip_moves_foot_forward_and_knee_lifts(name):
    """Kinematic check of the signs: set joint targets as positions, no dynamics."""
    robot = get_robot(name)
    model = robot.load_model()
    data = mujoco.MjData(model)
    robot.reset(model, data)
    lay = robot.layout
    base = foot_positions(robot, model, data)
    qpos0 = data.qpos.copy()
    for leg in range(4):
        # Hip: forward (+x) by a positive offset.
        data.qpos[:] = qpos0
        data.qpos[lay.hip_qpos[leg]] += robot.hip_sign[leg] * 0.2
        mujoco.mj_kinematics(model, data)
        assert foot_positions(robot, model, data)[leg, 0] > base[leg, 0] + 0.02
    if robot.name == "quadruped":
        # Knee: a positive offset (knee_sign applied) raises the foot.
        for leg in range(4):
            data.qpos[:] = qpos0
            data.qpos[lay.knee_qpos[leg]] += robot.knee_sign[leg] * 0.3
            mujoco.mj_kinematics(model, data)
            assert foot_positions(robot, model, data)[leg, 2] > base[leg, 2] + 0.03


def test_dmc_lift_offset_raises_foot_in_air():
    """The dm_control lift is a tendon: hang the robot up and check the foot rises."""
    robot = get_robot("dmc-quadruped")
    model = robot.load_model()
    model.opt.gravity[:] = 0
    data = mujoco.MjData(model)
    robot.reset(model, data)
    data.qpos[2] += 1.0  # in the air
    data.qvel[:] = 0
    mujoco.mj_forward(model, data)
    root = data.qpos[:7].copy()

    def settle(knee):
        data.ctrl[:] = robot.ctrl(np.zeros(4), knee)
        for _ in range(300):
            mujoco.mj_step(model, data)
            data.qpos[:7] = root  # hold the torso still
            data.qvel[:6] = 0
        mujoco.mj_kinematics(model, data)
        return foot_positions(robot, model, data)[:, 2]

    z0 = settle(np.zeros(4))
    z1 = settle(np.array([0.5, 0.0, 0.0, 0.0]))
    assert z1[0] > z0[0] + 0.05
    np.testing.assert_allclose(z1[1:], z0[1:], atol=0.02)


def test_ctrl_clips_to_ctrlrange():
    robot = get_robot("quadruped")
    model = robot.load_model()
    lo, hi = model.actuator_ctrlrange.T
    c = robot.ctrl(np.full(4, 100.0), np.full(4, 100.0))
    assert np.all(c <= hi) and np.all(c >= lo)
    lay = robot.layout
    # hip_sign = -1: a huge forward offset drives the hip to its lower limit.
    np.testing.assert_array_equal(c[lay.hip_ids], lo[lay.hip_ids])
    np.testing.assert_array_equal(c[lay.knee_ids], lo[lay.knee_ids])
    c = robot.ctrl(np.full(4, -100.0), np.full(4, -100.0))
    np.testing.assert_array_equal(c[lay.hip_ids], hi[lay.hip_ids])
    np.testing.assert_array_equal(c[lay.knee_ids], hi[lay.knee_ids])


def test_spec_naming_missing_actuator_raises():
    robot = get_robot("quadruped")
    bad = dataclasses.replace(robot, hip_actuators=("hip_LF", "hip_RF", "hip_nope", "hip_RH"))
    with pytest.raises(ModelError, match="hip_nope") as e:
        bad.load_model()
    assert "hip_actuators" in str(e.value)
    assert str(QUADRUPED_SCENE) in str(e.value)


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"knee_joints": ("knee_LF", "knee_RF", "knee_LH", "knee_XX")}, "knee_XX"),
        ({"torso_body": "trunk"}, "trunk"),
        ({"foot_sensors": ("touch_LF", "touch_RF", "touch_LH", "imu_gyro")}, "imu_gyro"),
        ({"home_key": "crouch"}, "crouch"),
        ({"other_neutral": ()}, "abduction_LF"),
        ({"hip_neutral": (0.9, 0.9, 0.9, 5.0)}, "hip_RH"),
        ({"hip_sign": (1, 1, 1, 0)}, "hip_sign"),
    ],
)
def test_spec_mismatch_raises_model_error(change, needle):
    bad = dataclasses.replace(get_robot("quadruped"), **change)
    with pytest.raises(ModelError, match=needle):
        bad.load_model()


def test_missing_model_file_raises(tmp_path):
    bad = dataclasses.replace(get_robot("quadruped"), xml_path=tmp_path / "missing.xml")
    with pytest.raises(ModelError, match="missing.xml"):
        bad.load_model()


def test_broken_model_file_raises_with_file_name(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody>'
                    '<actuator><position joint="nope"/></actuator></mujoco>')
    bad = dataclasses.replace(get_robot("quadruped"), xml_path=path)
    with pytest.raises(ModelError, match="broken.xml") as e:
        bad.load_model()
    assert "nope" in str(e.value)


def test_asset_paths_are_relative_to_package():
    assert QUADRUPED_SCENE.is_file()
    assert QUADRUPED_SCENE.parent.parent == Path(__file__).resolve().parent.parent / "assets"
    assert get_robot("quadruped").xml_path == QUADRUPED_SCENE


def test_dmc_quadruped_comes_from_installed_package():
    robot = get_robot("dmc-quadruped")
    model = robot.load_model()
    assert model.nu == 12
    assert model.body("torso").id >= 0
    # Walls, ball and rangefinders are gone; the floor is there.
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ball") == -1
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    assert not np.any(model.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER)
    # No copy of its XML in our tree.
    root = Path(__file__).resolve().parent.parent
    assert not list(root.glob("**/quadruped.xml"))
