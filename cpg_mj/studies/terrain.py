"""The ground of a course, built into the robot's model: boxes, ramps and heightfields.

Each segment of a :class:`~cpg_mj.studies.course.Course` becomes a box geom ``course_<j>``
whose top face runs over the segment's stretch of the x axis at its slope (a real ramp:
gravity stays vertical), with the segment's sliding friction; a rough segment also gets a
heightfield geom ``course_rough_<j>`` whose heights span ``+- rough_m`` about the surface
(the box lowered under it). A flat lead-in pad lies under the robot's start and a run-out
pad after the end. The model's own floor planes are moved down, out of the way.

The terrain geoms have a contact priority above every geom of the robot, so a foot on a segment slides
with the segment's friction (MuJoCo otherwise takes the larger of the two geoms').
Geom positions are compiled in (MuJoCo ignores later edits of a static geom's place), so
a course's model is built once, from the description, before any simulation.

:func:`ground_height` is the profile the model was built with; ``tests/test_course.py``
casts rays into the compiled model to check that the ground is where it says, with the
friction it says.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from cpg_mj.robots.spec import RobotSpec
from cpg_mj.studies.course import LEAD_IN_M, RUN_OUT_M, Course

PRIORITY_ABOVE = 1
"""The terrain geoms' contact priority is this much above the highest of the robot's own
geoms (a foot may carry a priority of its own)."""

WIDTH_M = 8.0
"""The narrowest terrain (m across). A course's terrain is as wide as twice its length with
the lead-in and run-out, so a robot whose heading drifts reaches the end before an edge."""
HFIELD_WIDTH_M = 16.0
"""Rough segments' heightfields are at most this wide (m); beyond, the box under them."""
THICKNESS_M = 0.3
CELL_M = 0.05
TERRAIN_SEED = 0x7E44A1
"""The rough segments' heights depend on the course only: every controller and seed walks
the same ground."""


@dataclasses.dataclass(frozen=True)
class CourseGround:
    """Where a course lies in a model: its start on the x axis and the height of each
    segment's ends (the surface, without the bumps of a rough segment)."""

    x0: float
    y0: float
    z_start: np.ndarray  # height at each segment's start, m
    z_end: np.ndarray
    starts: np.ndarray  # each segment's start, m from x0
    ends: np.ndarray
    friction: np.ndarray  # sliding friction of each segment
    rough: np.ndarray  # bump amplitude of each segment, m
    geoms: tuple[str, ...]

    def height(self, x) -> np.ndarray:
        """Surface height (m) at world ``x`` (flat before the lead-in and after the run-out)."""
        s = np.asarray(x, dtype=float) - self.x0
        knots_x = np.concatenate([[self.starts[0] - LEAD_IN_M - 2.0], np.ravel(np.column_stack([self.starts, self.ends])),
                                  [self.ends[-1] + RUN_OUT_M]])
        knots_z = np.concatenate([[self.z_start[0]], np.ravel(np.column_stack([self.z_start, self.z_end])),
                                  [self.z_end[-1]]])
        return np.interp(s, knots_x, knots_z)


def _profile(course: Course):
    starts = course.starts_m
    ends = starts + np.array([s.length for s in course.segments])
    z0, z = [], 0.0
    z1 = []
    for s in course.segments:
        z0.append(z)
        z += s.length * math.tan(math.radians(s.slope_deg))
        z1.append(z)
    return starts, ends, np.array(z0), np.array(z1)


def terrain_width(course: Course) -> float:
    """How wide (m) the terrain of ``course`` is (:data:`WIDTH_M`)."""
    return max(WIDTH_M, 2.0 * (course.length_m + LEAD_IN_M + RUN_OUT_M))


def _box(body, name, xa, za, xb, zb, friction, rgba, lower=0.0, priority=PRIORITY_ABOVE, width=WIDTH_M):
    """A box whose top face runs from (xa, za) to (xb, zb) (lowered by ``lower``)."""
    a = math.atan2(zb - za, xb - xa)
    half_len = 0.5 * math.hypot(xb - xa, zb - za)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    top = np.array([0.5 * (xa + xb), 0.0, 0.5 * (za + zb)]) - lower * n
    centre = top - 0.5 * THICKNESS_M * n
    quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
    return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_len, 0.5 * width, 0.5 * THICKNESS_M],
                         pos=centre.tolist(), quat=quat, friction=[friction, 0.005, 0.0001], priority=priority,
                         rgba=rgba), a, top, quat


def floor_friction(model: mujoco.MjModel) -> float:
    """Sliding friction of the model's first floor plane (1 without one): the ground of a
    segment that names no friction."""
    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    return float(model.geom_friction[planes[0], 0]) if planes.size else 1.0


def rough_heights(j: int, nrow: int, ncol: int) -> np.ndarray:
    """Heights in [0, 1] of rough segment ``j`` (0.5 = the surface), its first and last
    cells flat so the field meets its neighbours at the surface."""
    rng = np.random.default_rng([TERRAIN_SEED, int(j)])
    h = rng.uniform(0.0, 1.0, (nrow, ncol))
    h[:, :2] = 0.5
    h[:, -2:] = 0.5
    return h


def course_model(robot: RobotSpec, course: Course) -> tuple[mujoco.MjModel, CourseGround]:
    """The robot's model on the course's ground, and where that ground is."""
    spec = robot.model_spec()
    base = robot.load_model()
    data = mujoco.MjData(base)
    robot.reset(base, data)
    mujoco.mj_forward(base, data)
    torso = data.xpos[robot.layout.torso_id]
    x0, y0 = float(torso[0]) + LEAD_IN_M, float(torso[1])
    floor_mu = floor_friction(base)
    starts, ends, z0, z1 = _profile(course)
    depth = float(min(0.0, z0.min(), z1.min()))
    for g in spec.worldbody.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_PLANE:
            g.pos = [g.pos[0], g.pos[1], depth - 2.0]
    prio = int(base.geom_priority.max()) + PRIORITY_ABOVE if base.ngeom else PRIORITY_ABOVE
    mus = np.array([s.friction if s.friction is not None else floor_mu for s in course.segments])
    wb = spec.worldbody
    width = terrain_width(course)
    hf_width = min(width, HFIELD_WIDTH_M)
    # lead-in (under the start) and run-out pads, flat
    _box(wb, "course_lead_in", x0 - LEAD_IN_M - 2.0, 0.0, x0, 0.0, mus[0], [0.5, 0.5, 0.5, 1], priority=prio,
         width=width)
    names = []
    for j, s in enumerate(course.segments):
        xa, xb = x0 + starts[j], x0 + ends[j]
        shade = 0.42 + 0.12 * (j % 2)
        rgba = [shade, shade + 0.05 * (s.slope_deg != 0), shade + 0.25 * (mus[j] < 0.5 * floor_mu), 1]
        lower = s.rough_m + (0.001 if s.rough_m else 0.0)  # the box just under the field's lowest cell
        geom, a, top, quat = _box(wb, f"course_{j}", xa, z0[j], xb, z1[j], mus[j], rgba, lower=lower, priority=prio,
                                  width=width)
        names.append(f"course_{j}")
        if s.rough_m > 0:
            half_len = 0.5 * math.hypot(xb - xa, z1[j] - z0[j])
            ncol = int(round(2 * half_len / CELL_M)) + 1
            nrow = int(round(hf_width / CELL_M)) + 1
            spec.add_hfield(name=f"course_rough_{j}", size=[half_len, 0.5 * hf_width, 2 * s.rough_m, 0.1],
                            nrow=nrow, ncol=ncol, userdata=rough_heights(j, nrow, ncol).ravel().tolist())
            # the field's 0 height at surface - rough_m, 0.5 at the surface
            wb.add_geom(name=f"course_rough_{j}", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=f"course_rough_{j}",
                        pos=(top + 0.001 * np.array([-math.sin(a), 0.0, math.cos(a)]) + np.array([0.0, y0, 0.0])).tolist(),
                        quat=quat,
                        friction=[mus[j], 0.005, 0.0001], priority=prio, rgba=[0.45, 0.4, 0.35, 1])
    _box(wb, "course_run_out", x0 + ends[-1], z1[-1], x0 + ends[-1] + RUN_OUT_M, z1[-1], mus[-1],
         [0.5, 0.5, 0.5, 1], priority=prio, width=width)
    for g in spec.worldbody.geoms:
        if g.name.startswith("course_") and g.type == mujoco.mjtGeom.mjGEOM_BOX:
            g.pos = [g.pos[0], g.pos[1] + y0, g.pos[2]]
    model = spec.compile()
    robot.bind(model)
    return model, CourseGround(x0, y0, z0, z1, starts, ends, mus, np.array([s.rough_m for s in course.segments]),
                               tuple(names))


def check_course(ground: CourseGround, model: mujoco.MjModel, xs=None) -> float:
    """Largest gap (m) between :meth:`CourseGround.height` and a ray cast straight down into
    ``model`` at ``xs`` (default: 5 points per segment), rough segments left out."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if xs is None:
        xs = np.concatenate([ground.x0 + np.linspace(a + 0.02, b - 0.02, 5)
                             for a, b, r in zip(ground.starts, ground.ends, ground.rough) if r == 0])
    gid = np.zeros(1, dtype=np.int32)
    worst = 0.0
    top = float(max(ground.z_start.max(), ground.z_end.max())) + 5.0
    for x in np.asarray(xs, dtype=float):
        d = mujoco.mj_ray(model, data, np.array([x, ground.y0 + 1.5, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
        worst = max(worst, abs((top - d) - float(ground.height(x))) if d >= 0 else math.inf)
    return worst
