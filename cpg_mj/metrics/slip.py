"""Foot slip: how fast the feet slide while they carry the robot.

A foot that rolls on the ground does not slip even though its centre moves; what slides
is the material point of the foot that touches the ground. For each foot (the collision
geom of the body that holds its touch sensor, nearest the sensor's site), the contact
point is taken as the geom's lowest point (its centre minus its bounding radius along
world z for a sphere; the lowest vertex of its bounding box for other shapes), expressed
in the foot body's frame at sample k and carried to sample k + 1 by the body's motion
(forward kinematics of the recorded ``qpos``). Its horizontal displacement over one
sample, divided by the sample spacing, is the *slip speed* of that foot at k.

* ``foot_slip_speeds``: (T - 1, 4) m/s, NaN where the foot is not in contact (touch
  sensor reads no load at k or at k + 1).
* ``slip_ratio``: the mean slip speed over every in-contact sample of every foot, divided
  by the mean horizontal speed of the torso over the same window. 0 is perfect rolling
  contact, 1 means the feet slide as fast as the body moves. NaN when there is no contact
  or the body does not move.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

HEAVY_SLIP_RATIO = 0.3
"""A run whose slip ratio is above this slides more than it walks: reported as such."""


def foot_geoms(model: mujoco.MjModel, robot) -> list[int]:
    """The collision geom of each foot: in the body of the foot's touch sensor site, the
    colliding geom nearest that site."""
    out = []
    for name in robot.foot_sensors:
        s = model.sensor(name).id
        site = int(model.sensor_objid[s])
        body = int(model.site_bodyid[site])
        cands = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body
                 and (model.geom_contype[g] or model.geom_conaffinity[g])]
        if not cands:
            out.append(-1)
            continue
        d = [np.linalg.norm(model.geom_pos[g] - model.site_pos[site]) for g in cands]
        out.append(int(cands[int(np.argmin(d))]))
    return out


def _lowest_offset(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """World offset from geom g's centre to its lowest point (approximately)."""
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.array([0.0, 0.0, -float(model.geom_size[g, 0])])
    R = data.geom_xmat[g].reshape(3, 3)
    half = model.geom_size[g].copy()
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:  # radius, half-length along z
        r, h = half[0], half[1]
        axis = R[:, 2] * h
        end = axis if axis[2] < 0 else -axis
        return end + np.array([0.0, 0.0, -r])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    w = corners @ R.T
    return w[int(np.argmin(w[:, 2]))]


def foot_slip_speeds(model: mujoco.MjModel, robot, qpos: np.ndarray, contact: np.ndarray,
                     dt: float) -> np.ndarray:
    """Horizontal speed of each foot's contact material point, (T - 1, 4) m/s (see the
    module docstring); NaN out of contact.

    Forward kinematics runs once per sample; the geometry is then done for all samples
    at once.
    """
    qpos = np.asarray(qpos, dtype=float)
    contact = np.asarray(contact) > 0
    T = qpos.shape[0]
    geoms = foot_geoms(model, robot)
    data = mujoco.MjData(model)
    used = [j for j, g in enumerate(geoms) if g >= 0]
    g_ids = np.array([geoms[j] for j in used], dtype=int)
    b_ids = np.array([model.geom_bodyid[g] for g in g_ids], dtype=int)
    xpos = np.empty((T, len(used), 3))   # body origin
    xmat = np.empty((T, len(used), 3, 3))  # body orientation
    low = np.empty((T, len(used), 3))    # the geom's lowest point, world frame
    for k in range(T):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        xpos[k] = data.xpos[b_ids]
        xmat[k] = data.xmat[b_ids].reshape(-1, 3, 3)
        for n, g in enumerate(g_ids):
            low[k, n] = data.geom_xpos[g] + _lowest_offset(model, data, g)
    v = np.full((max(T - 1, 0), 4), np.nan)
    if T >= 2 and used:
        # the body-fixed point under the foot at k, carried to k + 1 by the body's motion
        local = np.einsum("tnji,tnj->tni", xmat[:-1], low[:-1] - xpos[:-1])
        carried = xpos[1:] + np.einsum("tnij,tnj->tni", xmat[1:], local)
        v[:, used] = np.linalg.norm(carried[..., :2] - low[:-1, :, :2], axis=-1) / dt
    both = contact[:-1] & contact[1:]
    return np.where(both, v, np.nan)


def slip_ratio(slip_speeds: np.ndarray, torso_pos: np.ndarray, dt: float) -> float:
    """Mean in-contact slip speed over the torso's mean horizontal speed (see the module
    docstring)."""
    s = np.asarray(slip_speeds, dtype=float)
    vals = s[np.isfinite(s)]
    p = np.asarray(torso_pos, dtype=float)
    if vals.size == 0 or p.shape[0] < 2:
        return math.nan
    body = float(np.mean(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=-1) / dt))
    if not body > 0:
        return math.nan
    return float(np.mean(vals) / body)


def run_slip_ratio(model: mujoco.MjModel, robot, rec, settle: float) -> float:
    """The slip ratio of one recorded run over its window (``t >= settle``); NaN for a run
    whose state is not finite."""
    t = np.asarray(rec["t"])
    w = t >= settle
    qpos = np.asarray(rec["qpos"])[w]
    if w.sum() < 2 or not np.all(np.isfinite(qpos)):
        return math.nan
    dt = float(t[1] - t[0])
    speeds = foot_slip_speeds(model, robot, qpos, np.asarray(rec["foot_contact"])[w], dt)
    return slip_ratio(speeds, np.asarray(rec["torso_pos"])[w], dt)
