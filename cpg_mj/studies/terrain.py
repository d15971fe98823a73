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


def _box(body, name, xa, za, xb, zb, friction, rgba, lower=0.0, priority=PRIORITY_ABOVE, width=WIDTH_M, y0=0.0,
         contact_kw=None):
    """A box whose top face runs from (xa, za) to (xb, zb) (lowered by ``lower``), at
    ``y0`` across; ``contact_kw`` its contact attributes (default: the sliding ``friction``
    and MuJoCo's defaults)."""
    a = math.atan2(zb - za, xb - xa)
    half_len = 0.5 * math.hypot(xb - xa, zb - za)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    top = np.array([0.5 * (xa + xb), y0, 0.5 * (za + zb)]) - lower * n
    centre = top - 0.5 * THICKNESS_M * n
    quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
    return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_len, 0.5 * width, 0.5 * THICKNESS_M],
                         pos=centre.tolist(), quat=quat, priority=priority, rgba=rgba,
                         **(contact_kw or {"friction": [friction, 0.005, 0.0001]})), a, top, quat


def floor_friction(model: mujoco.MjModel, robot: RobotSpec | None = None) -> float:
    """The ground of a segment that names no friction: the sliding friction of the model's
    first floor plane (1 without one), or with ``robot`` (the seamless ground) the friction
    of its foot on that floor (:func:`floor_contact`)."""
    if robot is not None:
        return floor_contact(model, robot).friction[0]
    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    return float(model.geom_friction[planes[0], 0]) if planes.size else 1.0


@dataclasses.dataclass(frozen=True)
class FloorContact:
    """The contact a foot makes with the robot's own floor, as MuJoCo resolves the pair:
    the geom of higher priority gives condim, friction, solref and solimp; at equal
    priority condim and friction are the larger, solref and solimp mixed by solmix."""

    condim: int
    friction: tuple[float, float, float]  # sliding, torsional, rolling
    solref: tuple[float, float]
    solimp: tuple[float, float, float, float, float]


MUJOCO_DEFAULT_CONTACT = FloorContact(3, (1.0, 0.005, 0.0001), (0.02, 1.0), (0.9, 0.95, 0.001, 0.5, 2.0))
"""A geom's contact parameters when its model names none."""


def floor_contact(model: mujoco.MjModel, robot: RobotSpec | None = None) -> FloorContact:
    """The contact of ``robot``'s first foot with ``model``'s first floor plane (the
    plane's own parameters without a robot, MuJoCo's defaults without a plane)."""
    from cpg_mj.metrics.slip import foot_geoms

    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    if not planes.size:
        return MUJOCO_DEFAULT_CONTACT
    feet = [g for g in (foot_geoms(model, robot) if robot is not None else []) if g >= 0]
    a = int(planes[0])
    if not feet:
        return _contact_of(model, a)
    b = feet[0]
    pa, pb = int(model.geom_priority[a]), int(model.geom_priority[b])
    if pa != pb:
        return _contact_of(model, a if pa > pb else b)
    sa, sb = float(model.geom_solmix[a]), float(model.geom_solmix[b])
    mix = 0.5 if sa + sb <= 0 else sa / (sa + sb)
    return FloorContact(int(max(model.geom_condim[a], model.geom_condim[b])),
                        tuple(float(x) for x in np.maximum(model.geom_friction[a], model.geom_friction[b])),
                        tuple(float(x) for x in mix * model.geom_solref[a] + (1 - mix) * model.geom_solref[b]),
                        tuple(float(x) for x in mix * model.geom_solimp[a] + (1 - mix) * model.geom_solimp[b]))


def _contact_of(model: mujoco.MjModel, g: int) -> FloorContact:
    return FloorContact(int(model.geom_condim[g]), tuple(float(x) for x in model.geom_friction[g]),
                        tuple(float(x) for x in model.geom_solref[g]), tuple(float(x) for x in model.geom_solimp[g]))


def rough_heights(j: int, nrow: int, ncol: int) -> np.ndarray:
    """Heights in [0, 1] of rough segment ``j`` (0.5 = the surface), its first and last
    cells flat so the field meets its neighbours at the surface."""
    rng = np.random.default_rng([TERRAIN_SEED, int(j)])
    h = rng.uniform(0.0, 1.0, (nrow, ncol))
    h[:, :2] = 0.5
    h[:, -2:] = 0.5
    return h


GROUNDS = ("boxes", "seamless")
"""How a course's ground is built (:func:`course_model`)."""
JOIN_BEVEL = math.tan(math.radians(8.0))
"""Seamless ground: a piece's extension under its neighbour falls away from the surface at
least this steeply (its slope against the lower of the two surfaces' slopes). A shallow
bevel keeps the surface's normal near the vertical where a sinking foot touches both pieces
(a frictionless ball on Go1's foot contact keeps 0.26 of its 0.3 m/s across a friction join
at 8 deg, 0.21 at 20 deg, 0.13 over boxes end to end)."""
JOIN_REACH_M = 0.5
"""Seamless ground: how far (m) each piece reaches under its neighbour (at most the length
of the neighbour's part it lies under); its end lies ``JOIN_REACH_M * JOIN_BEVEL`` (7 cm)
below the surface, deeper than a foot sinks (1.4 cm for Go1's)."""


@dataclasses.dataclass(frozen=True)
class _Part:
    xa: float
    za: float
    xb: float
    zb: float
    mu: float
    rough: float

    @property
    def slope(self) -> float:
        return (self.zb - self.za) / (self.xb - self.xa)


def ground_parts(x0: float, starts, ends, z0, z1, mus, rough) -> list[_Part]:
    """A course's ground profile, left to right: the flat lead-in pad (ending at ``x0``),
    each segment (``starts``, ``ends`` from ``x0``; heights ``z0``, ``z1``; friction
    ``mus``; bumps ``rough``) and the flat run-out pad."""
    return ([_Part(x0 - LEAD_IN_M - 2.0, 0.0, x0, 0.0, float(mus[0]), 0.0)]
            + [_Part(x0 + starts[j], z0[j], x0 + ends[j], z1[j], float(mus[j]), float(rough[j]))
               for j in range(len(starts))]
            + [_Part(x0 + ends[-1], z1[-1], x0 + ends[-1] + RUN_OUT_M, z1[-1], float(mus[-1]), 0.0)])


def seamless_pieces(parts: list) -> list[tuple[list[int], list[tuple[float, float]]]]:
    """The convex pieces of a ground profile: ``(parts, top polyline)`` each.

    ``parts`` (lead-in, segments, run-out, left to right, each with ``xa, za, xb, zb, mu,
    rough``) join into one piece while the friction stays the same and the profile bends
    only downwards (a convex top: a piece is a convex mesh). Where a piece ends at
    another smooth piece, the two reach under each other by :data:`JOIN_REACH_M`: the left
    one's extension falls away at the lower of the two slopes minus :data:`JOIN_BEVEL`,
    the right one's rises at the higher plus it, so each lies under the other's surface
    and no end face or corner of either is at the surface, where a foot that sinks into a
    soft contact would catch on it (boxes end to end have such a corner at every seam).
    A rough part (a heightfield on a lowered box) is a piece of its own, met end to end."""
    groups: list[list[int]] = []
    for i, p in enumerate(parts):
        q = parts[i - 1] if i else None
        if q is not None and not p.rough and not q.rough and p.mu == q.mu and p.slope <= q.slope + 1e-12:
            groups[-1].append(i)
        else:
            groups.append([i])
    out = []
    for g, idx in enumerate(groups):
        first, last = parts[idx[0]], parts[idx[-1]]
        pts = [(first.xa, first.za)] + [(parts[i].xb, parts[i].zb) for i in idx]
        if not first.rough and g > 0 and not parts[groups[g - 1][-1]].rough:
            left = parts[groups[g - 1][-1]]
            e = min(JOIN_REACH_M, left.xb - left.xa)
            pts.insert(0, (first.xa - e, first.za - (max(left.slope, first.slope) + JOIN_BEVEL) * e))
        if not last.rough and g + 1 < len(groups) and not parts[groups[g + 1][0]].rough:
            right = parts[groups[g + 1][0]]
            e = min(JOIN_REACH_M, right.xb - right.xa)
            pts.append((last.xb + e, last.zb + (min(last.slope, right.slope) - JOIN_BEVEL) * e))
        out.append((idx, pts))
    return out


def _mesh_piece(spec, name: str, pts, y0: float, width: float, contact: FloorContact, friction: float, rgba,
                priority: int):
    """A convex prism whose top is the polyline ``pts`` ((x, z), convex) across ``width``."""
    bottom = min(z for _, z in pts) - THICKNESS_M
    xz = list(pts) + [(pts[-1][0], bottom), (pts[0][0], bottom)]
    vert = [v for x, z in xz for y in (y0 - 0.5 * width, y0 + 0.5 * width) for v in (x, y, z)]
    mesh = spec.add_mesh()
    mesh.name = name
    mesh.uservert = vert
    return spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, priority=priority,
                                   rgba=rgba, **_contact_kw(contact, friction))


def _contact_kw(contact: FloorContact, friction: float) -> dict:
    """A terrain geom's contact attributes: ``contact``'s, with the sliding ``friction``."""
    return {"condim": contact.condim, "friction": [friction, contact.friction[1], contact.friction[2]],
            "solref": list(contact.solref), "solimp": list(contact.solimp)}


def _rough_field(spec, j: int, rough_m: float, xa, za, xb, zb, y0: float, hf_width: float, contact_kw: dict,
                 priority: int) -> None:
    """Rough segment ``j``'s heightfield geom ``course_rough_<j>``: its 0 height at the
    surface - ``rough_m``, 0.5 at the surface (a box lowered by ``rough_m`` + 1 mm under it)."""
    a = math.atan2(zb - za, xb - xa)
    half_len = 0.5 * math.hypot(xb - xa, zb - za)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    top = np.array([0.5 * (xa + xb), 0.0, 0.5 * (za + zb)]) - (rough_m + 0.001) * n  # the lowered box's top face
    quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
    ncol = int(round(2 * half_len / CELL_M)) + 1
    nrow = int(round(hf_width / CELL_M)) + 1
    spec.add_hfield(name=f"course_rough_{j}", size=[half_len, 0.5 * hf_width, 2 * rough_m, 0.1],
                    nrow=nrow, ncol=ncol, userdata=rough_heights(j, nrow, ncol).ravel().tolist())
    spec.worldbody.add_geom(name=f"course_rough_{j}", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=f"course_rough_{j}",
                            pos=(top + 0.001 * n + np.array([0.0, y0, 0.0])).tolist(),
                            quat=quat, priority=priority, rgba=[0.45, 0.4, 0.35, 1], **contact_kw)


def _seamless_ground(spec, course: Course, x0, y0, starts, ends, z0, z1, mus, width, hf_width, contact: FloorContact,
                     prio: int) -> list[str]:
    """The seamless ground (:func:`seamless_pieces`) into ``spec``; returns each segment's
    geom name (its piece's; a rough segment's lowered box)."""
    segs = course.segments
    parts = ground_parts(x0, starts, ends, z0, z1, mus, [s.rough_m for s in segs])
    names = [""] * len(segs)
    for k, (idx, pts) in enumerate(seamless_pieces(parts)):
        p = parts[idx[0]]
        if p.rough:
            j = idx[0] - 1
            name = f"course_{j}"
            shade = 0.42 + 0.12 * (j % 2)
            kw = _contact_kw(contact, p.mu)
            _box(spec.worldbody, name, p.xa, p.za, p.xb, p.zb, p.mu, [shade, shade, shade, 1], lower=p.rough + 0.001,
                 priority=prio, width=width, y0=y0, contact_kw=kw)
            _rough_field(spec, j, p.rough, p.xa, p.za, p.xb, p.zb, y0, hf_width, kw, prio)
        else:
            name = f"course_piece_{k}"
            shade = 0.42 + 0.12 * (k % 2)
            low = p.mu < 0.5 * contact.friction[0]
            _mesh_piece(spec, name, pts, y0, width, contact, p.mu, [shade, shade, shade + 0.25 * low, 1], prio)
        for i in idx:
            if 0 < i <= len(segs):
                names[i - 1] = name
    return names


def course_model(robot: RobotSpec, course: Course, ground: str = "boxes") -> tuple[mujoco.MjModel, CourseGround]:
    """The robot's model on the course's ground, and where that ground is.

    ``ground`` (:data:`GROUNDS`): ``boxes``, a box per segment end to end with MuJoCo's
    default contact; ``seamless``, convex pieces that reach under each other
    (:func:`seamless_pieces`) with the contact a foot makes on the robot's own floor
    (:func:`floor_contact`; only the sliding friction is the segment's)."""
    if ground not in GROUNDS:
        raise ValueError(f"unknown ground {ground!r} (one of {', '.join(GROUNDS)})")
    spec = robot.model_spec()
    base = robot.load_model()
    data = mujoco.MjData(base)
    robot.reset(base, data)
    mujoco.mj_forward(base, data)
    torso = data.xpos[robot.layout.torso_id]
    x0, y0 = float(torso[0]) + LEAD_IN_M, float(torso[1])
    contact = floor_contact(base, robot) if ground == "seamless" else MUJOCO_DEFAULT_CONTACT
    floor_mu = floor_friction(base, robot if ground == "seamless" else None)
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
    if ground == "seamless":
        names = _seamless_ground(spec, course, x0, y0, starts, ends, z0, z1, mus, width, hf_width, contact, prio)
        model = spec.compile()
        robot.bind(model)
        return model, CourseGround(x0, y0, z0, z1, starts, ends, mus, np.array([s.rough_m for s in course.segments]),
                                   tuple(names))
    # lead-in (under the start) and run-out pads, flat
    _box(wb, "course_lead_in", x0 - LEAD_IN_M - 2.0, 0.0, x0, 0.0, mus[0], [0.5, 0.5, 0.5, 1], priority=prio,
         width=width)
    names = []
    for j, s in enumerate(course.segments):
        xa, xb = x0 + starts[j], x0 + ends[j]
        shade = 0.42 + 0.12 * (j % 2)
        rgba = [shade, shade + 0.05 * (s.slope_deg != 0), shade + 0.25 * (mus[j] < 0.5 * floor_mu), 1]
        lower = s.rough_m + (0.001 if s.rough_m else 0.0)  # the box just under the field's lowest cell
        _box(wb, f"course_{j}", xa, z0[j], xb, z1[j], mus[j], rgba, lower=lower, priority=prio,
             width=width)
        names.append(f"course_{j}")
        if s.rough_m > 0:
            _rough_field(spec, j, s.rough_m, xa, z0[j], xb, z1[j], y0, hf_width, {"friction": [mus[j], 0.005, 0.0001]},
                         prio)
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
