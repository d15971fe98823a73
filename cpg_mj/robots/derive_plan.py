"""The first stages of a description's derivation (:mod:`cpg_mj.robots.derive`): which
actuator drives each named joint (converted, kept or added) and where each foot is."""

from __future__ import annotations

import mujoco
import numpy as np

from cpg_mj.robots.description import description_error
from cpg_mj.robots.mjcf import actuator_kind
from cpg_mj.robots.spec import LEGS


# ----------------------------------------------------------------------------- helpers
def element_names(model, objtype, n, pred=None) -> list[str]:
    out = []
    for i in range(n):
        nm = mujoco.mj_id2name(model, objtype, i)
        if nm and (pred is None or pred(i)):
            out.append(nm)
    return out


def valid_list(names: list[str], limit: int = 40) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def hinge(model, name: str, where: str, field: str) -> int:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    hinges = element_names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt,
                    lambda i: model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE)
    if j < 0:
        raise description_error(where, f"{field}: no joint {name!r}; the model's hinge joints are {valid_list(hinges)}")
    if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
        kind = mujoco.mjtJoint(model.jnt_type[j]).name.removeprefix("mjJNT_").lower()
        raise description_error(where, f"{field}: joint {name!r} is a {kind} joint, not a hinge")
    return j


def joint_actuators(model, j: int) -> list[int]:
    return [a for a in range(model.nu)
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == j]


def motor_limit(model, a: int) -> float | None:
    """|ctrlrange| x gear of a motor, capped by its forcerange; None if neither is set."""
    lims = []
    if model.actuator_ctrllimited[a]:
        lims.append(np.max(np.abs(model.actuator_ctrlrange[a])) * abs(model.actuator_gear[a, 0]))
    if model.actuator_forcelimited[a]:
        lims.append(np.max(np.abs(model.actuator_forcerange[a])))
    return float(min(lims)) if lims else None


def joint_limit(model, j: int) -> float | None:
    if model.jnt_actfrclimited[j]:
        return float(np.max(np.abs(model.jnt_actfrcrange[j])))
    return None


def drives(model, actuator: str, j: int) -> bool:
    """Whether the named actuator drives joint ``j`` directly (a joint transmission)."""
    a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
    return (j >= 0 and a >= 0 and model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and model.actuator_trnid[a, 0] == j)


def servo_roles(m, d: dict, where: str) -> list[tuple]:
    """``(leg, role, joint id or -1, actuator name or None, neutral, label)`` of every
    named joint and held actuator."""
    obj = mujoco.mjtObj
    roles = []
    for leg, L in zip(LEGS, d["legs"]):
        for role, jname, aname, neutral in (("hip", L.hip, L.hip_actuator, L.hip_neutral),
                                            ("knee", L.knee, L.knee_actuator, L.knee_neutral)):
            j = hinge(m, jname, where, f"[legs.{leg}] {role}")
            roles.append((leg, role, j, aname, neutral, f"[legs.{leg}] {role}"))
        for hname, value in L.hold:
            j = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, hname)
            if j < 0 and mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, hname) >= 0:
                roles.append((leg, "hold", -1, hname, value, f"[legs.{leg}] hold.{hname}"))
                continue
            j = hinge(m, hname, where, f"[legs.{leg}] hold")
            roles.append((leg, "hold", j, None, value, f"[legs.{leg}] hold.{hname}"))
    return roles


def servo_plan(m, d: dict, where: str) -> list[tuple]:
    """Which actuator drives each named joint, and what to convert or add:
    ``(leg, role, joint, actuator name, action, limit, neutral, label)``."""
    obj = mujoco.mjtObj
    plan, used = [], set()
    act_names = element_names(m, obj.mjOBJ_ACTUATOR, m.nu)
    for leg, role, j, aname, neutral, label in servo_roles(m, d, where):
        jn = mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j) if j >= 0 else None
        if aname is not None:
            a = mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, aname)
            if a < 0:
                raise description_error(where, f"{label}: no actuator {aname!r}; the model's actuators are {valid_list(act_names)}")
        else:
            acts = joint_actuators(m, j)
            if len(acts) > 1:
                names = ", ".join(mujoco.mj_id2name(m, obj.mjOBJ_ACTUATOR, a) or str(a) for a in acts)
                raise description_error(where, f"{label}: joint {jn!r} has several actuators ({names}); name one with "
                                  f"{role}_actuator")
            a = acts[0] if acts else -1
        limit = d["servo"].get("torque_limit", {}).get(role)
        if a < 0:
            if limit is None:
                limit = joint_limit(m, j)
            if limit is None:
                raise description_error(where, f"{label}: joint {jn!r} has no actuator, so a position servo is added, "
                                  f"but no torque limit is known: give [servo] torque_limit.{role} "
                                  "or the joint an actuatorfrcrange")
            plan.append((leg, role, j, f"cpgmj_{jn}", "added servo", limit, neutral, label))
            continue
        if a in used:
            raise description_error(where, f"{label}: actuator {mujoco.mj_id2name(m, obj.mjOBJ_ACTUATOR, a)!r} is named twice")
        used.add(a)
        kind = actuator_kind(m, a)
        an = mujoco.mj_id2name(m, obj.mjOBJ_ACTUATOR, a)
        if kind == "motor":
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                raise description_error(where, f"{label}: actuator {an!r} is a torque motor on a "
                                  "non-joint transmission; cpg-mj converts only joint motors")
            if limit is None:
                limit = motor_limit(m, a)
            if limit is None:
                limit = joint_limit(m, j)
            if limit is None:
                raise description_error(where, f"{label}: motor {an!r} has no ctrlrange, forcerange or joint "
                                  f"actuatorfrcrange: give [servo] torque_limit.{role}")
            plan.append((leg, role, j, an, "converted motor", limit, neutral, label))
        elif kind == "position":
            plan.append((leg, role, j, an, "model's servo", limit, neutral, label))
        else:
            raise description_error(where, f"{label}: actuator {an!r} is neither a torque motor nor a position "
                              "servo (its dynamics, gain or bias is another kind)")
    unused = [i for i in range(m.nu) if i not in used]
    if unused:
        a = unused[0]
        an = mujoco.mj_id2name(m, obj.mjOBJ_ACTUATOR, a) or str(a)
        tgt = ""
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            tgt = f" (joint {mujoco.mj_id2name(m, obj.mjOBJ_JOINT, m.actuator_trnid[a, 0])!r})"
        raise description_error(where, f"actuator {an!r}{tgt} is not named by any leg: add it to a leg's hold "
                          f"(e.g. hold = {{ {an} = 0.0 }})")
    return plan


def find_feet(m, d: dict, where: str) -> list[tuple]:
    """``(foot body id, point in body frame, site radius, touch name or None)`` per leg."""
    obj = mujoco.mjtObj
    feet = []
    for leg, L in zip(LEGS, d["legs"]):
        knee_j = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, L.knee)
        if L.foot is not None:
            b = mujoco.mj_name2id(m, obj.mjOBJ_BODY, L.foot)
            if b < 0:
                raise description_error(where, f"[legs.{leg}] foot: no body {L.foot!r}; the model's bodies are "
                                  f"{valid_list(element_names(m, obj.mjOBJ_BODY, m.nbody))}")
        else:
            b = int(m.jnt_bodyid[knee_j])
        bn = mujoco.mj_id2name(m, obj.mjOBJ_BODY, b)
        if not bn and L.touch is None:  # its touch sensor's site is added by body name
            raise description_error(where, f"[legs.{leg}] foot: the body of knee joint {L.knee!r} has no name; "
                                    "name it in the model, or give foot or touch")
        radius = 0.03
        if L.foot_pos is not None:
            point = np.asarray(L.foot_pos)
        else:
            geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b
                     and (m.geom_contype[g] or m.geom_conaffinity[g])]
            spheres = [g for g in geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
            pick = spheres if len(spheres) == 1 else geoms if len(geoms) == 1 else []
            if not pick:
                raise description_error(where, f"[legs.{leg}] foot: body {bn!r} has {len(geoms)} collision geoms "
                                  f"({len(spheres)} spheres): give foot_pos")
            g = pick[0]
            point = m.geom_pos[g].copy()
            radius = 1.5 * float(m.geom_size[g, 0]) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE \
                else float(m.geom_rbound[g])
        if L.touch is not None:
            s = mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, L.touch)
            if s < 0 or m.sensor_type[s] != mujoco.mjtSensor.mjSENS_TOUCH:
                touches = element_names(m, obj.mjOBJ_SENSOR, m.nsensor,
                                 lambda i: m.sensor_type[i] == mujoco.mjtSensor.mjSENS_TOUCH)
                raise description_error(where, f"[legs.{leg}] touch: no touch sensor {L.touch!r} "
                                  f"(touch sensors: {valid_list(touches) or 'none'})")
        feet.append((b, point, radius, L.touch))
    return feet
