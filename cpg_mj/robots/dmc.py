"""dm_control's suite quadruped as a model cpg-mj drives (the builder ``dmc-quadruped``).

Read from ``dm_control/suite/quadruped.xml`` of the installed dm-control package and edited
as its walk task does (floor, no walls, ball, terrain or rangefinders). Its yaw joints are
the hips and its ``lift`` tendon actuators the knees. It has no keyframe and no touch
sensors, so :func:`dmc_quadruped_spec` adds one ``<touch>`` per toe site
(``touch_front_left``, ...) and a ``home`` keyframe, found by letting the robot settle for
2 s from its default pose with every actuator at 0 (the neutral posture).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco

from cpg_mj.util.errors import ModelError

DMC_LEGS = ("front_left", "front_right", "back_left", "back_right")
# Time the dm_control quadruped is left to settle at neutral ctrl to make its keyframe (s).
_DMC_SETTLE_TIME = 2.0
# Half-size of the dm_control quadruped's floor (m).
_DMC_FLOOR_SIZE = 40


def dmc_suite_dir() -> Path:
    """The ``suite`` folder of the installed dm-control package (found without importing it)."""
    found = importlib.util.find_spec("dm_control")
    if found is None or not found.submodule_search_locations:
        raise ModelError("dm-control is not installed: the dmc-quadruped robot needs it")
    return Path(list(found.submodule_search_locations)[0]) / "suite"


def dmc_quadruped_spec(path: Path | None = None) -> mujoco.MjSpec:
    """dm_control's suite quadruped as an :class:`mujoco.MjSpec`, ready for cpg-mj.

    Read from ``dm_control/suite/quadruped.xml`` of the installed package and edited the
    way ``dm_control.suite.quadruped.make_model`` does for its walk task: walls, ball,
    target, terrain and rangefinders removed, floor half-size ``_DMC_FLOOR_SIZE`` m. Then
    adds one ``<touch>`` sensor per toe site, ``touch_front_left`` etc., and a ``home``
    keyframe: the state reached after settling for ``_DMC_SETTLE_TIME`` s from the default
    pose (torso 0.57 m up, joints at 0) with every actuator at 0, its neutral posture. The
    model keeps its own options (timestep 0.005 s, Euler integrator).

    Raises:
        ModelError: dm-control is missing, or its quadruped lacks an element edited here.
    """
    path = dmc_suite_dir() / "quadruped.xml" if path is None else Path(path)
    if not path.is_file():
        raise ModelError(f"dm-control's quadruped model {path} does not exist")
    spec = mujoco.MjSpec.from_file(str(path))
    try:
        for name in ("wall_px", "wall_py", "wall_nx", "wall_ny", "terrain"):
            spec.delete(_find(spec.geom, name, "geom", path))
        spec.delete(_find(spec.body, "ball", "body", path))
        spec.delete(_find(spec.site, "target", "site", path))
        spec.delete(_find(spec.hfield, "terrain", "hfield", path))
        for sensor in list(spec.sensors):
            if sensor.type == mujoco.mjtSensor.mjSENS_RANGEFINDER:
                spec.delete(sensor)
        _find(spec.geom, "floor", "geom", path).size = [_DMC_FLOOR_SIZE, _DMC_FLOOR_SIZE, 0.5]
        for leg in DMC_LEGS:
            _find(spec.site, f"toe_{leg}", "site", path)
            spec.add_sensor(
                name=f"touch_{leg}",
                type=mujoco.mjtSensor.mjSENS_TOUCH,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=f"toe_{leg}",
            )
        model = spec.compile()
    except ValueError as e:
        if isinstance(e, ModelError):
            raise
        text = "; ".join(line.strip() for line in str(e).splitlines() if line.strip())
        raise ModelError(f"{path} does not compile: {text}") from e
    data = mujoco.MjData(model)
    for _ in range(int(round(_DMC_SETTLE_TIME / model.opt.timestep))):
        mujoco.mj_step(model, data)
    spec.add_key(
        name="home",
        qpos=data.qpos.tolist(),
        act=data.act.tolist(),
        ctrl=[0.0] * model.nu,
    )
    return spec


def _find(getter, name: str, kind: str, path: Path):
    element = getter(name)
    if element is None:
        raise ModelError(f"{path} has no {kind} {name!r}")
    return element
