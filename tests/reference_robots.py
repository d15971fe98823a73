"""Hand-written RobotSpecs of our two first robots, kept as a reference: the description
files in ``assets/robots/`` must derive the same robots (``test_describe.py``)."""

from cpg_mj.robots.dmc import DMC_LEGS, dmc_quadruped_spec
from cpg_mj.robots.legs import LegMapping
from cpg_mj.robots.spec import LEGS, QUADRUPED_SCENE, RobotSpec


def _leg_names(fmt: str) -> tuple[str, str, str, str]:
    return tuple(fmt.format(leg) for leg in LEGS)


QUADRUPED = RobotSpec(
    name="quadruped",
    hip_actuators=_leg_names("hip_{}"),
    knee_actuators=_leg_names("knee_{}"),
    hip_joints=_leg_names("hip_{}"),
    knee_joints=_leg_names("knee_{}"),
    # Go1 axes: +hip angle swings the foot backward; a more negative knee folds the leg.
    hip_sign=(-1.0, -1.0, -1.0, -1.0),
    knee_sign=(-1.0, -1.0, -1.0, -1.0),
    hip_neutral=(0.9, 0.9, 0.9, 0.9),
    knee_neutral=(-1.8, -1.8, -1.8, -1.8),
    other_neutral=tuple((f"abduction_{leg}", 0.0) for leg in LEGS),
    torso_body="torso",
    foot_sensors=_leg_names("touch_{}"),
    standing_height=0.2763,
    hip_height=0.279,
    home_key="home",
    camera="track",
    xml_path=QUADRUPED_SCENE,
)
"""Our Go1-sized quadruped (``assets/quadruped``)."""


DMC_QUADRUPED = RobotSpec(
    name="dmc-quadruped",
    hip_actuators=tuple(f"yaw_{leg}" for leg in DMC_LEGS),
    knee_actuators=tuple(f"lift_{leg}" for leg in DMC_LEGS),
    hip_joints=tuple(f"yaw_{leg}" for leg in DMC_LEGS),
    # lift = (pitch - ankle) / 2: the pitch joint moves most when the lift changes.
    knee_joints=tuple(f"pitch_{leg}" for leg in DMC_LEGS),
    # The legs point diagonally out; +yaw turns a leg counter-clockwise seen from above,
    # which moves a right foot forward and a left foot backward.
    hip_sign=(-1.0, 1.0, -1.0, 1.0),
    # A larger lift-tendon length extends the leg (raises the torso).
    knee_sign=(-1.0, -1.0, -1.0, -1.0),
    hip_neutral=(0.0, 0.0, 0.0, 0.0),
    knee_neutral=(0.0, 0.0, 0.0, 0.0),
    other_neutral=tuple((f"extend_{leg}", 0.0) for leg in DMC_LEGS),
    torso_body="torso",
    foot_sensors=tuple(f"touch_{leg}" for leg in DMC_LEGS),
    standing_height=0.454,
    hip_height=0.454,
    home_key="home",
    camera="y",
    builder=dmc_quadruped_spec,
    # A 107 kg robot with long legs: the 0.25 rad / 0.4 rad of ours leaves its feet loaded
    # and it shuffles in place (0.0 +- 0.03 m/s in every mode, hip phase errors up to 0.25
    # cycles). A 0.5 rad swing and a 1.0 rad lift make walk reach +0.32 m/s and trot +0.23;
    # 0.7 rad, 1.2 rad and a 0.6 duty factor move 7 of 8 modes forward (assets/robots/dmc-quadruped.toml,
    # experiments/tune_mapping.py).
    mapping=LegMapping(hip_amplitude=0.7, knee_lift=1.2, duty_factor=0.6),
)
"""dm_control's suite quadruped (about 107 kg), loaded from the installed package."""

ROBOTS = {r.name: r for r in (QUADRUPED, DMC_QUADRUPED)}
