"""Courses and their ground: the terrain is where the course says, with the friction it says."""

import math

import mujoco
import numpy as np
import pytest

from cpg_mj.robots.registry import get_robot
from cpg_mj.studies.course import SHIPPED, CourseError, course_from_dict, read_course
from cpg_mj.studies.terrain import check_course, course_model, terrain_width

MIXED = {"segment": [{"duration_s": 4.0, "speed_mps": 0.25},
                     {"length_m": 2.0, "speed_mps": 0.4, "slope_deg": 10.0, "friction": 0.4},
                     {"length_m": 2.0, "speed_mps": 0.3, "slope_deg": -6.0},
                     {"length_m": 1.5, "speed_mps": 0.3, "rough_m": 0.02,
                      "push": [{"at_s": 1.0, "direction": "+y", "dv_mps": 0.5}]}]}


def test_shipped_courses_load():
    names = {p.stem: read_course(p) for p in SHIPPED.glob("*.toml")}
    assert {"speed-step", "climb"} <= set(names)
    step = names["speed-step"]
    assert [s.speed_mps for s in step.segments] == [0.15, 0.7] and step.by_clock.all() and step.nominal_s == 35.0
    climb = names["climb"]
    assert max(s.slope_deg for s in climb.segments) >= 10 and not climb.by_clock.any()


def test_segments_are_on_the_clock_until_the_first_length_segment_then_on_the_odometer():
    c = course_from_dict(MIXED, "mixed")
    assert c.starts_m.tolist() == [0.0, 1.0, 3.0, 5.0] and c.length_m == 6.5
    assert c.segment_at(3.9, 5.0) == 0  # on the clock: position does not matter yet
    assert c.segment_at(4.5, 0.5) == 1  # clock part over: the odometer, at least segment 1
    assert c.segment_at(4.5, 3.2) == 2 and c.segment_at(50.0, 9.0) == 3
    assert not c.finished(50.0, 6.4) and c.finished(0.0, 6.5)
    (t, dv), = c.kicks()
    assert t == pytest.approx(c.starts_s[3] + 1.0) and dv.tolist() == [0.0, 0.5, 0.0]
    with pytest.raises(CourseError, match="after the segment's nominal end"):
        course_from_dict({"segment": [{"duration_s": 1.0, "speed_mps": 0.3,
                                       "push": [{"at_s": 2.0, "direction": "+x", "dv_mps": 1}]}]}, "late")


def test_the_ground_is_where_the_course_says():
    robot = get_robot("quadruped")
    course = course_from_dict(MIXED, "mixed")
    model, ground = course_model(robot, course)
    assert check_course(ground, model) < 1e-9  # rays cast into the compiled model hit the profile
    # the climb rises by length x tan(slope), the descent falls likewise
    assert ground.z_end[1] == pytest.approx(2.0 * math.tan(math.radians(10.0)))
    assert ground.z_end[2] - ground.z_start[2] == pytest.approx(-2.0 * math.tan(math.radians(6.0)))
    # the rough segment's bumps span +- rough_m about the surface
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = np.zeros(1, dtype=np.int32)
    h = []
    for x in ground.x0 + np.linspace(5.2, 6.3, 120):
        d = mujoco.mj_ray(model, data, np.array([x, ground.y0 + 1.0, 5.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1,
                          gid)
        h.append(5.0 - d - float(ground.height(x)))
        assert model.geom(int(gid[0])).name == "course_rough_3"
    assert 0.01 < max(h) <= 0.02 + 1e-9 and -0.02 - 1e-9 <= min(h) < -0.01
    # a robot whose heading drifts finds the ground far to the side too: the terrain is
    # twice as wide as the course is long (the ramp is at its height 0.45 widths across)
    side = 0.45 * terrain_width(course)
    x = ground.x0 + 1.0
    for dy in (side, -side):
        d = mujoco.mj_ray(model, data, np.array([x, ground.y0 + dy, 5.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
        assert 5.0 - d == pytest.approx(float(ground.height(x)), abs=1e-9)
    assert side > course.length_m
    # the original floor is out of the way, below the lowest ground
    planes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    assert all(model.geom_pos[g, 2] < min(ground.z_start.min(), ground.z_end.min()) - 1.0 for g in planes)


def test_a_foot_on_a_patch_slides_with_the_patchs_friction():
    robot = get_robot("quadruped")
    course = course_from_dict({"segment": [{"length_m": 2.0, "speed_mps": 0.3, "friction": 0.3}]}, "ice")
    model, ground = course_model(robot, course)
    data = mujoco.MjData(model)
    robot.reset(model, data)
    for _ in range(200):
        mujoco.mj_step(model, data)
    lead = model.geom("course_lead_in").id
    foot = [c for c in data.contact[:data.ncon] if lead in (c.geom1, c.geom2)]
    assert foot, "the robot stands on the lead-in pad (the first segment's friction)"
    assert all(c.friction[0] == pytest.approx(0.3) for c in foot)
    assert model.geom_priority[lead] > max(model.geom_priority[g] for g in range(model.ngeom) if model.geom_bodyid[g])


def _smooth_xs(ground, pad=0.3, n=120):
    """Points along every smooth segment and across its joins (rough segments left out)."""
    xs = np.concatenate([ground.x0 + np.linspace(a - pad, b + pad, n) for a, b in zip(ground.starts, ground.ends)])
    rough = [(a - 0.01, b + 0.01) for a, b, r in zip(ground.starts, ground.ends, ground.rough) if r]
    return np.array([x for x in xs if not any(a <= x - ground.x0 <= b for a, b in rough)])


def test_the_seamless_ground_is_where_the_course_says_and_hides_every_join_below_its_surface():
    from cpg_mj.studies import terrain as tr

    robot = get_robot("go1")
    course = course_from_dict(MIXED, "mixed")
    model, ground = course_model(robot, course, ground="seamless")
    # rays across the joins too hit the profile (mesh vertices are single precision)
    assert check_course(ground, model, _smooth_xs(ground)) < 1e-6
    # one piece per stretch of the same friction that bends only downwards: the climb's
    # flat and ramp meet at a concave foot (two pieces), its top is inside one
    _, climb = course_model(robot, read_course(SHIPPED / "climb.toml"), ground="seamless")
    assert climb.geoms == ("course_piece_0", "course_piece_1", "course_piece_1")
    # every terrain geom makes the contact a foot makes on Go1's own floor, the sliding
    # friction the segment's
    floor = tr.floor_contact(robot.load_model(), robot)
    terrain = [g for g in range(model.ngeom) if model.geom(g).name.startswith("course_")]
    assert floor.condim == 6 and all(model.geom_condim[g] == 6 for g in terrain)
    assert all(np.allclose(model.geom_solimp[g], floor.solimp) for g in terrain)
    assert model.geom_friction[model.geom("course_piece_1").id, 0] == pytest.approx(0.4)
    # where two pieces meet, each reaches under the other, below its surface by at least
    # the bevel times the distance from the join: no corner of a piece is at the surface
    parts = tr.ground_parts(ground.x0, ground.starts, ground.ends, ground.z_start, ground.z_end, ground.friction,
                            ground.rough)
    pieces = tr.seamless_pieces(parts)
    checked = 0
    for idx, pts in pieces:
        for x, z in pts:
            inside = any(parts[i].xa - 1e-12 <= x <= parts[i].xb + 1e-12 for i in idx)
            if not inside:  # an extension's point, under the neighbour's surface
                join = min((parts[i].xa for i in idx), key=lambda xa: abs(xa - x)) if x < parts[idx[0]].xa \
                    else parts[idx[-1]].xb
                assert float(ground.height(x)) - z >= tr.JOIN_BEVEL * abs(x - join) - 1e-12
                assert float(ground.height(x)) - z >= 0.05
                checked += 1
    assert checked == 4  # two smooth joins (the rough segment is met end to end)


def _ball_on(build: str, x_start: float):
    """A 2 kg ball of Go1's foot contact, frictionless, on a flat course with a friction
    join at 1 m; returns its speed after sliding 2 s from ``x_start`` at 0.3 m/s."""
    from cpg_mj.studies import terrain as tr

    go1 = get_robot("go1")
    contact = tr.floor_contact(go1.load_model(), go1)
    course = course_from_dict({"segment": [{"length_m": 1.0, "speed_mps": 0.3},
                                           {"length_m": 1.0, "speed_mps": 0.3, "friction": 0.5}]}, "join")
    starts, ends, z0, z1 = tr._profile(course)
    mus = np.array([1.0, 0.5])
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    if build == "seamless":
        tr._seamless_ground(spec, course, 0.0, 0.0, starts, ends, z0, z1, mus, 4.0, 4.0, contact, 1)
    else:  # boxes end to end with the same soft contact
        tr._box(spec.worldbody, "lead", -2.6, 0.0, 0.0, 0.0, 1.0, [1, 1, 1, 1], priority=1, width=4.0,
                contact_kw=tr._contact_kw(contact, 1.0))
        for j in range(2):
            tr._box(spec.worldbody, f"b{j}", starts[j], z0[j], ends[j], z1[j], mus[j], [1, 1, 1, 1], priority=1,
                    width=4.0, contact_kw=tr._contact_kw(contact, mus[j]))
    ball = spec.worldbody.add_body(pos=[x_start, 0, 0.03])
    ball.add_freejoint()
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=2.0, condim=1, priority=5,
                  solref=list(contact.solref), solimp=list(contact.solimp))
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    sink = 0.02 - data.qpos[2]
    data.qvel[0] = 0.3
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert not data.warning.number.any()
    return float(data.qvel[0]), float(data.qpos[0]), float(sink)


def test_a_ball_sunk_in_a_soft_contact_slides_across_the_seamless_grounds_joins_not_across_boxes():
    v, x, sink = _ball_on("boxes", -0.3)  # the seam between the lead-in and the first box
    assert sink > 0.01 and x > 0.0 and v < 0.15  # it sinks 1.4 cm and the next box's corner brakes it
    v, x, _ = _ball_on("seamless", -0.3)  # the same friction: one piece, nothing to cross
    assert v == pytest.approx(0.3, abs=1e-3)
    v_box, _, _ = _ball_on("boxes", 0.7)
    v, x, _ = _ball_on("seamless", 0.7)  # the friction join: the pieces reach under each other
    assert x > 1.1 and v > 0.8 * 0.3 > 1.5 * v_box
