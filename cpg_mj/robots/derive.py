"""The derivation of a :class:`~cpg_mj.robots.spec.RobotSpec` from a parsed description
(:mod:`cpg_mj.robots.description`): servos, feet, scene, standing keyframe, signs (the
stages are listed in :mod:`cpg_mj.robots.description`)."""

from __future__ import annotations

import contextlib
import copy
import math
import pickle
from pathlib import Path

import mujoco
import numpy as np

from cpg_mj.robots.builders import find_builder
from cpg_mj.robots.derive_plan import drives, element_names, find_feet, servo_plan, valid_list
from cpg_mj.robots.description import (
    MIN_UPRIGHT,
    SERVO_ERROR_RAD,
    SERVO_KEYS,
    ZETA,
    description_error,
    resolve_model_path,
)
from cpg_mj.robots.mjcf import file_label, model_files, sha256
from cpg_mj.robots.spec import LEGS, RobotSpec
from cpg_mj.util.errors import ModelError


def _quat_from_axes(x, y) -> list[float]:
    x = np.asarray(x, float) / np.linalg.norm(x)
    y = np.asarray(y, float)
    y = y - x * (x @ y)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.column_stack([x, y, z]).ravel())
    return q.tolist()


@contextlib.contextmanager
def captured_mujoco_warnings():
    """MuJoCo's warnings during a derivation recorded in :data:`MUJOCO_WARNINGS` instead of
    printed, so that a refusal is one line (the callback only records: an exception raised
    inside it would abort the process)."""
    try:
        old = mujoco.get_mju_user_warning()
    except Exception:  # noqa: BLE001 - no getter on this build: restore the default
        old = None
    MUJOCO_WARNINGS.clear()
    mujoco.set_mju_user_warning(_record_warning)
    try:
        yield MUJOCO_WARNINGS
    finally:
        mujoco.set_mju_user_warning(old)


MUJOCO_WARNINGS: list[str] = []
"""MuJoCo warnings of the last derivation (at most 100 kept)."""


def _record_warning(msg) -> None:
    if len(MUJOCO_WARNINGS) < 100:
        MUJOCO_WARNINGS.append(str(msg))


def _compile_source(d: dict, path: Path, where: str):
    """The model's MjSpec (from the file or its builder), compiled once: ``(spec, model,
    model_path, files)``. Unnamed actuators are named after their target (so a published
    model whose motors are named only by their joint works)."""
    model_path = resolve_model_path(d["model"], path.parent, where)
    try:
        if d["builder"]:
            builder = find_builder(d["builder"], where)
            try:
                spec = builder(model_path)
            except (ModelError, ValueError):
                raise
            except Exception as e:  # noqa: BLE001 - a registered builder's bug: one line
                raise description_error(where, f"builder {d['builder']!r} failed: "
                                        f"{type(e).__name__}: {' '.join(str(e).split())[:200]}") from None
            if not isinstance(spec, mujoco.MjSpec):
                raise description_error(where, f"builder {d['builder']!r} did not return a mujoco.MjSpec")
        else:
            spec = mujoco.MjSpec.from_file(str(model_path))
        _name_unnamed(spec)
        model0 = spec.compile()
    except ValueError as e:
        if isinstance(e, ModelError):
            raise
        text = "; ".join(x.strip() for x in str(e).splitlines() if x.strip())
        raise description_error(where, f"model {model_path} does not compile: {text}") from None
    return spec, model0, model_path, model_files(spec, model_path)


def _name_unnamed(spec) -> None:
    """Give every unnamed actuator a name (``cpgmj_<target>``, else ``cpgmj_actuator<i>``)."""
    taken = {a.name for a in spec.actuators if a.name}
    for i, a in enumerate(spec.actuators):
        if a.name:
            continue
        base = f"cpgmj_{a.target}" if a.target else f"cpgmj_actuator{i}"
        name, n = base, 1
        while name in taken:
            name, n = f"{base}_{n}", n + 1
        a.name = name
        taken.add(name)


def _torso(m, d: dict, where: str) -> tuple[int, int]:
    """The torso body's id and its free joint's id."""
    obj = mujoco.mjtObj
    torso = mujoco.mj_name2id(m, obj.mjOBJ_BODY, d["torso"])
    if torso < 0:
        raise description_error(where, f"torso: no body {d['torso']!r}; the model's bodies are "
                          f"{valid_list(element_names(m, obj.mjOBJ_BODY, m.nbody))}")
    ja = m.body_jntadr[torso]
    if ja < 0 or m.jnt_type[ja] != mujoco.mjtJoint.mjJNT_FREE:
        frees = [mujoco.mj_id2name(m, obj.mjOBJ_BODY, m.jnt_bodyid[j]) for j in range(m.njnt)
                 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        raise description_error(where, f"torso: body {d['torso']!r} has no free joint "
                          f"(bodies with one: {valid_list([f for f in frees if f]) or 'none'})")
    return torso, ja


def _edit_servos(spec, m, d: dict, plan) -> None:
    """Convert, add or retune the planned servos in ``spec`` (gains but kv)."""
    obj = mujoco.mjtObj
    for leg, role, j, an, action, limit, neutral, label in plan:
        if action == "added servo":
            act = spec.add_actuator(name=an, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                    target=mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j))
        else:
            act = spec.actuator(an)
        if action == "model's servo" and not any(role in d["servo"].get(k, {}) for k in SERVO_KEYS):
            continue
        kp = d["servo"].get("kp", {}).get(role, limit / SERVO_ERROR_RAD if limit else None)
        if kp is None:  # a model's servo with only kv given
            kp = float(m.actuator_gainprm[mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, an), 0])
        act.set_to_position(kp=kp, kv=0.0)
        direct = action == "added servo" or drives(m, an, j)
        if direct:
            act.gear = [1, 0, 0, 0, 0, 0]
        if direct and m.jnt_limited[j]:
            act.ctrlrange = m.jnt_range[j].tolist()
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        elif direct:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if limit:
            act.forcerange = [-limit, limit]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _edit_scene(spec, m, d: dict, plan, feet, torso: int, where: str):
    """Foot sensors, floor, light, camera and the keyframe slot; the edited model compiled.

    Returns ``(model, sensors, camera, neutral_q)``."""
    obj = mujoco.mjtObj
    sensors = []
    for leg, (b, point, radius, touch) in zip(LEGS, feet):
        if touch is not None:
            sensors.append(touch)
            continue
        body = spec.body(mujoco.mj_id2name(m, obj.mjOBJ_BODY, b))
        site = body.add_site(name=f"cpgmj_foot_{leg}", pos=point.tolist(), size=[radius, 0, 0],
                             type=mujoco.mjtGeom.mjGEOM_SPHERE, group=5)
        spec.add_sensor(name=f"cpgmj_touch_{leg}", type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=obj.mjOBJ_SITE, objname=site.name)
        sensors.append(f"cpgmj_touch_{leg}")
    if not any(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE for g in range(m.ngeom)):
        spec.worldbody.add_geom(name="cpgmj_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0, 0, 0.05], rgba=[0.45, 0.5, 0.55, 1])
    if m.nlight == 0:
        spec.worldbody.add_light(name="cpgmj_light", pos=[0, 0, 6], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    camera, keyframe = d["camera"], d["keyframe"]
    if camera is not None and mujoco.mj_name2id(m, obj.mjOBJ_CAMERA, camera) < 0:
        raise description_error(where, f"camera: no camera {camera!r} (cameras: "
                          f"{valid_list(element_names(m, obj.mjOBJ_CAMERA, m.ncam)) or 'none'})")
    if keyframe is not None and mujoco.mj_name2id(m, obj.mjOBJ_KEY, keyframe) < 0:
        raise description_error(where, f"keyframe: no keyframe {keyframe!r} (keyframes: "
                          f"{valid_list(element_names(m, obj.mjOBJ_KEY, m.nkey)) or 'none'})")
    # size the camera from the leg length at the neutral pose (computed on the first model)
    neutral_q = m.qpos0.copy()
    for leg, role, j, an, action, limit, neutral, label in plan:
        if action == "added servo" or drives(m, an, j):
            neutral_q[m.jnt_qposadr[j]] = neutral
    dat = mujoco.MjData(m)
    dat.qpos[:] = neutral_q
    mujoco.mj_kinematics(m, dat)
    foot_w = np.array([dat.xpos[b] + dat.xmat[b].reshape(3, 3) @ pt for b, pt, _, _ in feet])
    reach = float(dat.xpos[torso, 2] - foot_w[:, 2].min())
    if camera is None:
        s = max(reach, 0.1)
        torso_spec = spec.body(d["torso"])
        torso_spec.add_camera(name="cpgmj_track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                              pos=[0.0, -5.0 * s, 1.6 * s], quat=_quat_from_axes([1, 0, 0], [0, 0.3, 1]))
        camera = "cpgmj_track"
    for k in list(spec.keys):
        if k.name != keyframe:
            spec.delete(k)
    spec.add_key(name="cpgmj_home", qpos=m.qpos0.tolist())
    try:
        model = spec.compile()
    except ValueError as e:
        text = "; ".join(x.strip() for x in str(e).splitlines() if x.strip())
        raise description_error(where, f"the edited model does not compile: {text}") from None
    return model, sensors, camera, neutral_q


def _gains(spec, model, m, d: dict, plan, neutral_q):
    """kv from the inertia at the neutral pose; the recorded servo table. ``(servos, data)``."""
    obj = mujoco.mjtObj
    data = mujoco.MjData(model)
    data.qpos[:] = neutral_q if model.nq == m.nq else model.qpos0
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    servos = []
    for leg, role, j, an, action, limit, neutral, label in plan:
        a = mujoco.mj_name2id(model, obj.mjOBJ_ACTUATOR, an)
        kp = float(model.actuator_gainprm[a, 0])
        if j >= 0:
            dof = model.jnt_dofadr[j]
            inertia = float(M[dof, dof])
        else:
            inertia = float("nan")
        derive_kv = action != "model's servo" or "kv" in d["servo"] and role in d["servo"]["kv"]
        if derive_kv:
            kv = d["servo"].get("kv", {}).get(role)
            if kv is None:
                kv = 2.0 * ZETA[role] * math.sqrt(kp * inertia)
            model.actuator_biasprm[a, 2] = -kv
        kv = abs(float(model.actuator_biasprm[a, 2]))
        fn = math.sqrt(kp / inertia) / (2 * math.pi) if inertia > 0 else float("nan")
        zeta = kv / (2 * math.sqrt(kp * inertia)) if inertia > 0 else float("nan")
        lim = float(np.max(np.abs(model.actuator_forcerange[a]))) if model.actuator_forcelimited[a] else None
        servos.append({"leg": leg, "role": role, "actuator": an,
                           "joint": mujoco.mj_id2name(model, obj.mjOBJ_JOINT, j) if j >= 0 else None,
                           "source": action, "torque_limit": lim, "kp": kp, "kv": kv, "inertia": inertia,
                           "natural_hz": fn, "damping_ratio": zeta})
        act = spec.actuator(an)  # keep the spec in step (for export)
        act.biasprm = model.actuator_biasprm[a].tolist()
    return servos, data


def _neutral_ctrl(model, plan, where: str) -> np.ndarray:
    neutral_ctrl = np.zeros(model.nu)
    for leg, role, j, an, action, limit, neutral, label in plan:
        neutral_ctrl[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, an)] = neutral
    lo = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 0], -np.inf)
    hi = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 1], np.inf)
    for i in np.flatnonzero((neutral_ctrl < lo) | (neutral_ctrl > hi)):
        lab = next(p[7] for p in plan if p[3] == model.actuator(i).name)
        raise description_error(where, f"{lab}: neutral {neutral_ctrl[i]:g} is outside the range "
                          f"[{lo[i]:g}, {hi[i]:g}] of {model.actuator(i).name!r}")
    return neutral_ctrl


def _pose(model, data, d: dict, feet, ja: int, neutral_q, neutral_ctrl, where: str) -> None:
    """Put ``data`` at the start pose: the keyframe, or the neutral angles with the torso
    upright and the lowest foot on the floor; each foot must be below its knee."""
    keyframe = d["keyframe"]
    if keyframe is not None:
        mujoco.mj_resetDataKeyframe(model, data, model.key(keyframe).id)
    else:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = neutral_q
    data.ctrl[:] = neutral_ctrl
    mujoco.mj_kinematics(model, data)
    for leg, L, (b, pt, _, _) in zip(LEGS, d["legs"], feet):
        kj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, L.knee)
        fz = (data.xpos[b] + data.xmat[b].reshape(3, 3) @ pt)[2]
        kz = data.xanchor[kj, 2]
        if not fz < kz - 1e-3:
            raise description_error(where, f"[legs.{leg}] foot: the foot point of body "
                              f"{model.body(b).name!r} is not below knee {L.knee!r} at the standing pose "
                              f"({fz - kz:+.3f} m): check foot, foot_pos and the neutral angles")
    if keyframe is None:
        fw = np.array([data.xpos[b] + data.xmat[b].reshape(3, 3) @ pt for b, pt, _, _ in feet])
        rad = np.array([r for _, _, r, _ in feet]) / 1.5
        fq = model.jnt_qposadr[ja]
        data.qpos[fq:fq + 2] = 0.0
        data.qpos[fq + 2] += -float(np.min(fw[:, 2] - rad)) + 0.005
        data.qpos[fq + 3:fq + 7] = [1, 0, 0, 0]


def _standing_keyframe(spec, model, data, d: dict, plan, feet, torso: int, ja: int, sensors,
                       neutral_q, where: str):
    """Settle, check that it stands, store ``cpgmj_home``. ``(key id, neutral ctrl,
    standing height, hip height)``."""
    keyframe = d["keyframe"]
    neutral_ctrl = _neutral_ctrl(model, plan, where)
    _pose(model, data, d, feet, ja, neutral_q, neutral_ctrl, where)
    settle = d["settle_s"] if keyframe is None else min(d["settle_s"], 1.0)
    start_q = data.qpos.copy()
    start_act = data.act.copy()
    for _ in range(round(settle / model.opt.timestep)):
        mujoco.mj_step(model, data)
    problem = _stand_problem(model, data, torso, sensors)
    z0, z1 = float(start_q[model.jnt_qposadr[ja] + 2]), float(data.xpos[torso, 2])
    if not problem and z1 < 0.75 * z0:
        problem = f"the torso sinks from {z0:.3f} m to {z1:.3f} m (the legs give way)"
    if not problem:
        for leg, role, j, an, action, limit, neutral, label in plan:
            if (action == "added servo" or drives(model, an, j)) and role != "hold":
                err = float(data.qpos[model.jnt_qposadr[j]] - neutral)
                if abs(err) > 0.25:
                    problem = (f"joint {model.joint(j).name!r} ({label}) ends {err:+.2f} rad from its "
                               "neutral angle (the servo cannot hold the pose)")
                    break
    if problem:
        what = f"keyframe {keyframe!r}" if keyframe else "the neutral pose"
        raise description_error(where, f"{what} does not stand: after {settle:g} s at the neutral targets {problem}")
    k = model.key("cpgmj_home").id
    model.key_qpos[k] = data.qpos if keyframe is None else start_q
    model.key_act[k] = data.act if keyframe is None else start_act
    model.key_qvel[k] = 0.0
    model.key_ctrl[k] = neutral_ctrl
    key_spec = spec.key("cpgmj_home")
    key_spec.qpos = model.key_qpos[k].tolist()
    key_spec.ctrl = neutral_ctrl.tolist()
    mujoco.mj_resetDataKeyframe(model, data, k)
    mujoco.mj_forward(model, data)
    standing = float(data.xpos[torso, 2])
    hip_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, L.hip) for L in d["legs"]]
    hip_height = float(np.mean(data.xanchor[hip_ids, 2]))
    return k, neutral_ctrl, standing, hip_height


def _signs(model, data, torso: int, plan, feet, where: str) -> dict:
    """Hip and knee signs from the kinematics at the keyframe (``data`` there)."""
    R = data.xmat[torso].reshape(3, 3)
    signs = {"hip": [], "knee": []}
    by_role = {(p[0], p[1]): p for p in plan}
    for leg, (b, pt, _, _) in zip(LEGS, feet):
        for role, axis in (("hip", 0), ("knee", 2)):
            an = by_role[(leg, role)][3]
            move = _foot_motion(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, an), b, pt)
            dv = R.T @ move
            if abs(dv[axis]) < 0.05 * np.linalg.norm(dv) or np.linalg.norm(dv) == 0:
                what = "forward" if role == "hip" else "up"
                raise description_error(where, f"[legs.{leg}] {role}: actuator {an!r} hardly moves the foot {what} "
                                  f"(torso frame motion {np.round(dv, 4).tolist()} per rad)")
            signs[role].append(1.0 if dv[axis] > 0 else -1.0)
    return signs


def derive(d: dict, path: Path, raw: bytes, where: str) -> RobotSpec:
    """The robot a parsed description ``d`` (read from ``path``, bytes ``raw``) describes;
    it carries its compiled model and the edited MJCF behind it (``RobotSpec.mjcf``)."""
    spec, m, model_path, files = _compile_source(d, path, where)
    torso, ja = _torso(m, d, where)
    plan = servo_plan(m, d, where)
    feet = find_feet(m, d, where)
    _edit_servos(spec, m, d, plan)
    model, sensors, camera, neutral_q = _edit_scene(spec, m, d, plan, feet, torso, where)
    servos, data = _gains(spec, model, m, d, plan, neutral_q)
    k, neutral_ctrl, standing, hip_height = _standing_keyframe(
        spec, model, data, d, plan, feet, torso, ja, sensors, neutral_q, where)
    signs = _signs(model, data, torso, plan, feet, where)
    mujoco.mj_resetDataKeyframe(model, data, k)
    derived = {
        "hip_sign": signs["hip"], "knee_sign": signs["knee"],
        "standing_height": standing, "hip_height": hip_height,
        "keyframe_qpos": model.key_qpos[k].tolist(), "neutral_ctrl": neutral_ctrl.tolist(),
        "servos": servos, "camera": camera, "foot_sensors": sensors,
        "mass": float(np.sum(model.body_mass)),
        "compiled_model_sha256": model_sha256(model),
    }
    file_hashes = {"description": {path.name: sha256(raw)},
                   "model": {file_label(f, model_path): sha256(f.read_bytes()) for f in files}}
    return _assemble(d, path, plan, signs, sensors, standing, hip_height, camera, model, model_path,
                     {"files": file_hashes, "derived": derived, "model_path": model_path,
                      "model_file_paths": tuple(files)}, spec)


def _assemble(d: dict, path: Path, plan, signs, sensors, standing, hip_height, camera, model,
              model_path, provenance, spec) -> RobotSpec:
    def per(role, field):
        return tuple(next(p for p in plan if p[0] == leg and p[1] == role)[field] for leg in LEGS)

    return RobotSpec(
        name=d["name"],
        hip_actuators=per("hip", 3), knee_actuators=per("knee", 3),
        hip_joints=tuple(L.hip for L in d["legs"]), knee_joints=tuple(L.knee for L in d["legs"]),
        hip_sign=tuple(signs["hip"]), knee_sign=tuple(signs["knee"]),
        hip_neutral=per("hip", 6), knee_neutral=per("knee", 6),
        other_neutral=tuple((p[3], p[6]) for p in plan if p[1] == "hold"), torso_body=d["torso"],
        foot_sensors=tuple(sensors), standing_height=standing, hip_height=hip_height,
        home_key="cpgmj_home", camera=camera, xml_path=model_path, mapping=d["mapping"], compiled=model,
        description=path, motor=d.get("motor"), origin=d["origin"] or str(model_path),
        provenance=provenance,
        mjcf=(spec.to_xml(), str(spec.modelfiledir or model_path.parent)),  # the edited MjSpec, in step with the compiled model
    )


def model_sha256(model) -> str:
    return sha256(pickle.dumps(model))


def _stand_problem(model, data, torso: int, sensors) -> str:
    for w in range(int(mujoco.mjtWarning.mjNWARNING)):
        if data.warning[w].number:
            return f"MuJoCo warned {mujoco.mjtWarning(w).name.removeprefix('mjWARN_')}"
    if not np.all(np.isfinite(data.qpos)):
        return "the state is not finite"
    up = float(data.xmat[torso, 8])
    if up < MIN_UPRIGHT:
        return f"the torso tilts {math.degrees(math.acos(max(-1.0, min(1.0, up)))):.0f} deg"
    for c in data.contact[:data.ncon]:
        if torso in (model.geom_bodyid[c.geom[0]], model.geom_bodyid[c.geom[1]]):
            return "the torso touches the floor"
    for name in sensors:
        s = model.sensor(name)
        if data.sensordata[s.adr[0]] <= 0:
            return f"foot sensor {name!r} reads no load (the robot rests on something else)"
    return ""


def _foot_motion(model, data, a: int, body: int, point) -> np.ndarray:
    """World motion of a foot point per unit increase of actuator ``a``'s length."""
    mujoco.mj_forward(model, data)
    q0 = data.qpos.copy()
    length0 = float(data.actuator_length[a])
    grad = np.zeros(model.nv)
    h = 1e-6
    for i in range(model.nv):
        if model.jnt_type[model.dof_jntid[i]] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        dq = np.zeros(model.nv)
        dq[i] = h
        q = q0.copy()
        mujoco.mj_integratePos(model, q, dq, 1.0)
        data.qpos[:] = q
        mujoco.mj_fwdPosition(model, data)
        grad[i] = (data.actuator_length[a] - length0) / h
    data.qpos[:] = q0
    mujoco.mj_kinematics(model, data)
    p0 = data.xpos[body] + data.xmat[body].reshape(3, 3) @ point
    n2 = float(grad @ grad)
    step = 1e-4
    q = q0.copy()
    mujoco.mj_integratePos(model, q, grad / n2 * step, 1.0)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    p1 = data.xpos[body] + data.xmat[body].reshape(3, 3) @ point
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    return (p1 - p0) / step


def model_servos(robot, model) -> list[dict]:
    data = mujoco.MjData(model)
    robot.reset(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    out = []
    for role, acts, joints in (("hip", robot.hip_actuators, robot.hip_joints),
                               ("knee", robot.knee_actuators, robot.knee_joints)):
        for an, jn in zip(acts, joints):
            a, j = model.actuator(an).id, model.joint(jn).id
            kp, kv = float(model.actuator_gainprm[a, 0]), abs(float(model.actuator_biasprm[a, 2]))
            inertia = float(M[model.jnt_dofadr[j], model.jnt_dofadr[j]])
            out.append({"role": role, "actuator": an, "source": "model's servo", "kp": kp, "kv": kv,
                            "natural_hz": math.sqrt(kp / inertia) / (2 * math.pi),
                            "damping_ratio": kv / (2 * math.sqrt(kp * inertia))})
    return out


def copy_model(model):
    """An independent copy of a compiled model."""
    return copy.deepcopy(model)
