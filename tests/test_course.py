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
