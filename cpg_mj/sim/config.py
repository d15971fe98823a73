"""What one simulation run is: :class:`SimConfig` (robot, network, leg mapping, gait
frequency, control rate, noise, physics overrides) with its bounds."""

from __future__ import annotations

import dataclasses
import math
import os

import mujoco
import mujoco.batch

from cpg_mj.network.params import CPGParams
from cpg_mj.robots.legs import LegMapping
from cpg_mj.robots.registry import get_robot
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import excerpt, number

RECORD_FIELDS = (
    "t", "torso_pos", "torso_quat", "torso_up", "hip_angle", "knee_angle", "foot_contact",
    "foot_force", "power", "cpg_x", "ctrl", "mode_index", "qpos", "actuator_power", "actuator_force_sq",
)
"""Per-sample arrays of a recording (sample k is the state after k + 1 control steps)."""

NWARNING = int(mujoco.mjtWarning.mjNWARNING)
WARNING_NAMES = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_") for i in range(NWARNING)]


MAX_SECONDS = 3600.0
"""Longest run (simulated s): a recording is ~1 MB per 20 s, all kept in memory."""

MAX_FREQUENCY_HZ = 10.0
"""Fastest gait: at least 10 control steps (100 Hz) per gait cycle."""

MAX_CONTROL_HZ = 10000.0
"""Fastest control rate (Hz): a control step of 0.1 ms, below any robot's timestep."""

MAX_SETTLE_CYCLES = 1000.0
"""Most network periods settled before a run: the locked state is reached in ~10."""

MAX_FRICTION = 100.0
"""Largest friction coefficient: real contacts are below ~2; 100 is already no sliding."""

MAX_ADDED_MASS_KG = 1000.0
"""Largest mass added to the torso (kg): ten times the heaviest robot we drive."""

MAX_NETWORK_STEPS = 10**7
"""Most RK4 network steps one simulation may need (settling plus the run): a 3600 s run at
10 Hz needs 2.5e6. A tiny ``frequency_hz`` (``1e-300``) would ask for 1e303 steps and
hang, so it is refused when the configuration is made."""

MAX_SETTLE_STEPS = 2 * 10**5
"""Most RK4 steps to settle onto the limit cycle (about 10 s of numpy at ~30 us a step;
``frequency_hz = 0.01`` with 10 settle cycles needs 1e5)."""

MAX_BLEND_CYCLES = 10.0
"""Longest blend of a smoothed mode switch (gait cycles)."""

MAX_HIP_RADIUS_CAP = 100.0
"""Largest ``hip_radius_cap``: a CPG's radius a hundred times its limit cycle's is a
diverging network, refused by the run's checks whatever the cap."""

SIM_BOUNDS = {
    "seconds": {"gt": 0, "le": MAX_SECONDS},
    "frequency_hz": {"gt": 0, "le": MAX_FREQUENCY_HZ},
    "control_hz": {"gt": 0, "le": MAX_CONTROL_HZ},
    "ramp_s": {"ge": 0, "le": MAX_SECONDS},
    "qpos_noise_rad": {"ge": 0, "le": 1.0},
    "phase_noise_rad": {"ge": 0, "le": 2 * math.pi},
    "state_noise": {"ge": 0, "le": 1.0},
    "settle_cycles": {"ge": 0, "le": MAX_SETTLE_CYCLES},
    "added_mass_kg": {"ge": 0, "le": MAX_ADDED_MASS_KG},
    "switch_blend_cycles": {"ge": 0, "le": MAX_BLEND_CYCLES},
}
"""Bounds of SimConfig's numeric fields (one set, whichever way a value enters)."""

MAX_CPG_SUBSTEPS = 100
"""Most RK4 network steps per control step (a smaller dt is refused, not run for hours)."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Everything that defines a physics run except the schedule and the seed.

    Attributes:
        robot: the :class:`~cpg_mj.robots.spec.RobotSpec` driven. A registry name or a
            description file path given here is resolved once, when the configuration is
            made (:func:`cpg_mj.robots.registry.get_robot`); the field then holds the spec,
            which every consumer (and every worker process) uses as it is.
        seconds: simulated time (s). > 0.
        frequency_hz: gait frequency: one network period per gait cycle (Hz). > 0.
        control_hz: control rate (Hz); the model timestep must divide its period.
        ramp_s: time over which the motion is ramped in from standing (s). >= 0.
        mapping: the CPG-to-joint mapping; ``None`` uses the robot's default
            (:attr:`cpg_mj.robots.spec.RobotSpec.mapping`), the same for every mode.
        cpg: network parameters (the paper's by default; dt is an upper bound here).
        qpos_noise_rad: std of the seeded perturbation of every hinge joint (rad).
        phase_noise_rad: std of the seeded shift of the network's starting phase (rad).
        state_noise: std of the seeded noise on every network state, relative to 2A.
        settle_cycles: network periods integrated from the ideal state before the run,
            so the run starts on the locked limit cycle.
        friction: sliding friction coefficient given to every geom (``None``: the
            model's own). MuJoCo uses the larger of a contact pair's coefficients, so
            setting every geom is what makes the foot-floor contact use this value.
        added_mass_kg: mass added to the torso (kg), its inertia scaled with it. >= 0.
        switch_blend_cycles: how a schedule's mode switch is made. 0 (default): the
            paper's instant switch of the transition matrix (Fig. 6). > 0: the
            coefficients ``c`` are blended linearly from the old matrix to the new one
            over this many gait cycles (rounded to whole control steps), a smoothed
            switch (:meth:`cpg_mj.network.cpg.CPGNetwork.set_coeffs`).
        hip_radius_cap: the largest normalised CPG radius (``hypot(x, v / B) / 2A``, 1 on
            average over the limit cycle) the warped and linear hips follow. None
            (default): any, so a CPG that swells above its limit cycle while it relocks
            after a mode switch swings its leg harder than the gait's amplitude; a number
            >= 1: the radius is capped there. A cap above the limit cycle's own largest
            radius (the van der Pol cycle is not a circle: its radius varies a few percent
            around it) leaves a locked gait unchanged and caps only the swell of a relock.
    """

    robot: str | RobotSpec = "quadruped"
    seconds: float = dataclasses.field(default=20.0, metadata={"help": "simulated time, s", "flag": "seconds"})
    frequency_hz: float = dataclasses.field(default=2.0, metadata={"help": "gait frequency, Hz", "flag": "frequency"})
    control_hz: float = 100.0
    ramp_s: float = 1.0
    mapping: LegMapping | None = None
    cpg: CPGParams = CPGParams()
    qpos_noise_rad: float = 0.01
    phase_noise_rad: float = 0.1
    state_noise: float = 0.01
    settle_cycles: float = 10.0
    friction: float | None = None
    added_mass_kg: float = 0.0
    switch_blend_cycles: float = 0.0
    hip_radius_cap: float | None = None

    def __post_init__(self):
        for name, bounds in SIM_BOUNDS.items():
            object.__setattr__(self, name, number(getattr(self, name), name, **bounds))
        if self.friction is not None:
            object.__setattr__(self, "friction", number(self.friction, "friction", gt=0, le=MAX_FRICTION))
        if self.hip_radius_cap is not None:
            object.__setattr__(self, "hip_radius_cap",
                               number(self.hip_radius_cap, "hip_radius_cap", ge=1.0, le=MAX_HIP_RADIUS_CAP))
        if self.mapping is not None and not isinstance(self.mapping, LegMapping):
            raise ParameterError(f"mapping must be a LegMapping or None, got {type(self.mapping).__name__}")
        if not isinstance(self.cpg, CPGParams):
            raise ParameterError(f"cpg must be a CPGParams, got {type(self.cpg).__name__}")
        if isinstance(self.robot, os.PathLike):
            object.__setattr__(self, "robot", os.fspath(self.robot))
        if not isinstance(self.robot, (str, RobotSpec)):
            raise ParameterError(
                f"robot must be a registry name, a description file path or a RobotSpec, got {excerpt(self.robot)}"
            )
        if isinstance(self.robot, str):
            # resolved once, here: the configuration carries the spec, never a name
            object.__setattr__(self, "robot", get_robot(self.robot))
        if self.cpg.n != 4:
            raise ParameterError(f"a quadruped needs 4 CPGs, cpg_init has {self.cpg.n}")
        self.network_params()  # refuses a network step too small for the control rate
        settle, run = self.network_steps()
        if settle + run > MAX_NETWORK_STEPS or settle > MAX_SETTLE_STEPS:
            raise ParameterError(
                f"this run needs {settle + run:.3g} RK4 network steps per simulation ({settle:.3g} to settle "
                f"{self.settle_cycles:g} cycles at {self.frequency_hz:g} Hz, {run:.3g} to run); at most "
                f"{MAX_NETWORK_STEPS:.0e} ({MAX_SETTLE_STEPS:.0e} to settle): raise frequency_hz or lower "
                f"settle_cycles / seconds"
            )

    @property
    def robot_name(self) -> str:
        """The robot's name (its RobotSpec's ``name``)."""
        return self.robot.name

    def network_steps(self) -> tuple[float, float]:
        """RK4 steps one network takes ``(settling, run)``: the work the config implies.

        Settling integrates ``settle_cycles`` periods at the control-mapped step, i.e.
        ``settle_cycles * n / (control_dt * frequency_hz)`` steps with ``n`` RK4 steps per
        control step; the run takes ``n`` per control step.
        """
        params, n = self.network_params()
        settle = self.settle_cycles * self.cpg.period / params.dt
        return float(settle), float(n * self.seconds * self.control_hz)

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def steps(self) -> int:
        """Number of control steps (recorded samples)."""
        return int(round(self.seconds * self.control_hz))

    def network_params(self) -> tuple[CPGParams, int]:
        """Network parameters with the step that maps one control step, and RK4 steps per control step."""
        per_control = self.control_dt * self.frequency_hz * self.cpg.period
        n = max(1, math.ceil(per_control / self.cpg.dt - 1e-9))
        if n > MAX_CPG_SUBSTEPS:
            raise ParameterError(
                f"cpg dt = {self.cpg.dt:g} needs {n} RK4 steps per control step (at most "
                f"{MAX_CPG_SUBSTEPS}); use dt >= {per_control / MAX_CPG_SUBSTEPS:.3g}"
            )
        return self.cpg.replace(dt=per_control / n), n


