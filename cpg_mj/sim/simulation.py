"""The CPG network drives a MuJoCo quadruped: one simulation or a batch of them.

Per control step (``control_hz``, default 100 Hz):

1. the network advances by the network time of one control step, ``control_dt * f *
   2 pi / B`` (f the gait frequency in Hz), in RK4 steps no longer than ``params.dt``,
   so that one network period is one gait cycle and the paper's parameters keep their
   meaning;
2. the leg mapping (:mod:`cpg_mj.robots.legs`) turns ``x_i`` and ``dx_i/dt`` into hip and knee
   targets, ramped in over ``ramp_s`` with a smoothstep from the standing keyframe;
3. MuJoCo advances ``substeps`` physics steps with those position targets;
4. the checks MuJoCo does not make loudly: any warning counter above 0 (MuJoCo resets a
   diverged state silently and only counts it), a non-finite state, time not advancing.
   A simulation that fails is frozen and its failure and time are recorded.

The batched path runs every simulation of a :class:`mujoco.batch.Batch` with one
network per simulation in the network's batch dimension; the single path runs a plain
:class:`mujoco.MjData`. Both give identical arrays for the same inputs.

Schedules in physics count control steps: ``"0:bound,1500:mode4,2000:trot"`` switches at
15 s and 20 s at 100 Hz.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Sequence

import mujoco
import mujoco.batch
import numpy as np

from cpg_mj.network.cpg import CPGNetwork, NetworkState, limit_cycle_states
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule
from cpg_mj.robots.legs import LegMapping, leg_targets
from cpg_mj.robots.spec import RobotSpec, get_robot, torso_up_from_quat
from cpg_mj.sim.recording import Recording
from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import excerpt, number

RECORD_FIELDS = (
    "t", "torso_pos", "torso_quat", "torso_up", "hip_angle", "knee_angle", "foot_contact",
    "foot_force", "power", "cpg_x", "ctrl", "mode_index", "qpos", "actuator_power", "actuator_force_sq",
)
"""Per-sample arrays of a recording (sample k is the state after k + 1 control steps)."""

NWARNING = int(mujoco.mjtWarning.mjNWARNING)
_WARNING_NAMES = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_") for i in range(NWARNING)]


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
        robot: a registry name, a robot description file path or a
            :class:`~cpg_mj.robots.spec.RobotSpec` (see :func:`cpg_mj.robots.spec.get_robot`).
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
    """

    robot: str | RobotSpec = "quadruped"
    seconds: float = 20.0
    frequency_hz: float = 2.0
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

    def __post_init__(self):
        for name, bounds in SIM_BOUNDS.items():
            object.__setattr__(self, name, number(getattr(self, name), name, **bounds))
        if self.friction is not None:
            object.__setattr__(self, "friction", number(self.friction, "friction", gt=0, le=MAX_FRICTION))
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
        if isinstance(self.robot, str) and self.robot.endswith(".toml"):
            # a description file: loaded (and registered by its name in this process) once;
            # the configuration holds the name, and the provenance the file's hashes
            object.__setattr__(self, "robot", get_robot(self.robot).name)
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
        """The robot's name (a RobotSpec's ``name``, or the registry name / path given)."""
        return self.robot.name if isinstance(self.robot, RobotSpec) else str(self.robot)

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


@dataclasses.dataclass
class _Plan:
    """What one batch needs, derived once from the config, schedules and seeds."""

    robot: RobotSpec
    model: mujoco.MjModel
    substeps: int
    net_params: CPGParams
    cpg_substeps: int
    schedules: list[Schedule]
    seeds: list[int]
    qpos0: np.ndarray  # (nsim, nq)
    qvel0: np.ndarray
    ctrl0: np.ndarray
    x0: np.ndarray  # (nsim, 5)
    v0: np.ndarray
    free_qpos: int
    hinge_qpos: np.ndarray


def apply_physics_overrides(model: mujoco.MjModel, robot: RobotSpec, config: SimConfig) -> None:
    """Apply ``config.friction`` and ``config.added_mass_kg`` to a compiled model in place."""
    if config.friction is not None:
        model.geom_friction[:, 0] = config.friction
    if config.added_mass_kg:
        torso = robot.layout.torso_id
        m0 = model.body_mass[torso]
        model.body_mass[torso] = m0 + config.added_mass_kg
        model.body_inertia[torso] *= (m0 + config.added_mass_kg) / m0


def check_run(config: SimConfig) -> tuple[RobotSpec, mujoco.MjModel, int]:
    """What only the robot's model can tell about a config, checked before any work.

    Loads the robot, applies the physics overrides, and checks that the control period is
    a whole number of model timesteps and the network step fits the control rate.

    Returns:
        ``(robot, model, substeps)``: physics steps per control step.

    Raises:
        ParameterError, ModelError: with a one-line reason.
    """
    robot = get_robot(config.robot)
    model = robot.load_model()
    apply_physics_overrides(model, robot, config)
    ts = model.opt.timestep
    if not (math.isfinite(ts) and ts > 0):
        raise ParameterError(f"robot {robot.name!r}: model timestep must be > 0, got {ts}")
    sub = config.control_dt / ts
    substeps = int(round(sub))
    if substeps < 1 or abs(sub - substeps) > 1e-6:
        raise ParameterError(
            f"control period {config.control_dt:g} s is not a whole number of model timesteps ({ts:g} s)"
        )
    config.network_params()
    return robot, model, substeps


def _plan(config: SimConfig, schedules: Sequence[Schedule], seeds: Sequence[int]) -> _Plan:
    robot, model, substeps = check_run(config)
    for s in schedules:
        if not isinstance(s, Schedule):
            raise ParameterError("schedules must be Schedule objects")
        if s.n != 4:
            raise ParameterError(f"schedule modes have {s.n} CPGs, the quadruped needs 4")
        last = s.switch_steps()[-1]
        if last >= config.steps:
            raise ParameterError(f"schedule switch at control step {last} is beyond the run ({config.steps} steps)")
    for sd in seeds:
        if isinstance(sd, bool) or not isinstance(sd, (int, np.integer)) or sd < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {sd!r}")

    torso = robot.layout.torso_id
    jnt = model.body_jntadr[torso]
    if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
        raise ParameterError(f"robot {robot.name!r}: torso body needs a free joint")
    free_qpos = int(model.jnt_qposadr[jnt])
    hinge = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    hinge_qpos = model.jnt_qposadr[hinge]

    data = mujoco.MjData(model)
    robot.reset(model, data)
    net_params, cpg_substeps = config.network_params()
    nsim = len(schedules)
    qpos0 = np.empty((nsim, model.nq))
    qvel0 = np.empty((nsim, model.nv))
    ctrl0 = np.empty((nsim, model.nu))
    x0 = np.empty((nsim, 5))
    v0 = np.empty((nsim, 5))
    amp = 2 * net_params.A
    firsts = list(dict.fromkeys(s.entries[0][1] for s in schedules))
    settled_x, settled_v = limit_cycle_states(net_params, firsts, 0.0, config.settle_cycles)
    settled = {m.c: (settled_x[j], settled_v[j]) for j, m in enumerate(firsts)}
    for i, (s, sd) in enumerate(zip(schedules, seeds)):
        rng = np.random.default_rng(int(sd))
        q = data.qpos.copy()
        q[hinge_qpos] += rng.normal(0.0, config.qpos_noise_rad, hinge_qpos.size)
        qpos0[i], qvel0[i], ctrl0[i] = q, data.qvel, data.ctrl
        xs, vs = settled[s.entries[0][1].c]
        # rotate the whole network along its cycle by a seeded phase, then add state noise
        th = rng.normal(0.0, config.phase_noise_rad)
        c, sn = math.cos(th), math.sin(th)
        xr = xs * c + (vs / net_params.B) * sn
        vr = (-xs * sn + (vs / net_params.B) * c) * net_params.B
        x0[i] = xr + rng.normal(0.0, config.state_noise * amp, 5)
        v0[i] = vr + rng.normal(0.0, config.state_noise * amp * net_params.B, 5)
    return _Plan(robot, model, substeps, net_params, cpg_substeps, list(schedules), list(seeds),
                 qpos0, qvel0, ctrl0, x0, v0, free_qpos, hinge_qpos)


def _ramp(t: float, ramp_s: float) -> float:
    if ramp_s <= 0 or t >= ramp_s:
        return 1.0
    u = t / ramp_s
    return u * u * (3.0 - 2.0 * u)


class _Recorder:
    """Preallocated per-sample arrays for nsim simulations."""

    def __init__(self, plan: _Plan, steps: int):
        n, T = len(plan.schedules), steps
        self.a = {
            "t": np.empty(T),
            "torso_pos": np.empty((n, T, 3)),
            "torso_quat": np.empty((n, T, 4)),
            "torso_up": np.empty((n, T)),
            "hip_angle": np.empty((n, T, 4)),
            "knee_angle": np.empty((n, T, 4)),
            "foot_contact": np.empty((n, T, 4), dtype=bool),
            "foot_force": np.empty((n, T, 4)),
            "power": np.empty((n, T)),
            "cpg_x": np.empty((n, T, 4)),
            "ctrl": np.empty((n, T, plan.model.nu)),
            "mode_index": np.empty((n, T), dtype=np.int64),
            "qpos": np.empty((n, T, plan.model.nq)),
            "actuator_power": np.empty((n, T, plan.model.nu)),
            "actuator_force_sq": np.empty((n, T, plan.model.nu)),
        }
        lay = plan.robot.layout
        self.p = plan
        self.robot = plan.robot
        self.knee_q = lay.knee_qpos
        self.foot_adr = lay.foot_adr
        self.f = plan.free_qpos

    def store(self, k0: int, ids: np.ndarray, n: int, qpos, sensordata, power, cpg_x, ctrl, mode_index,
              act_power=None, act_force_sq=None):
        """Samples ``k0 .. k0 + n - 1`` of simulations ``ids`` (arrays (len(ids), n, ...))."""
        a, f = self.a, self.f
        a["actuator_power"][ids[:, None], np.arange(k0, k0 + n)[None, :]] = act_power[:, :n]
        a["actuator_force_sq"][ids[:, None], np.arange(k0, k0 + n)[None, :]] = act_force_sq[:, :n]
        sl = (ids[:, None], np.arange(k0, k0 + n)[None, :])
        a["torso_pos"][sl] = qpos[:, :n, f:f + 3]
        quat = qpos[:, :n, f + 3:f + 7]
        a["torso_quat"][sl] = quat
        a["torso_up"][sl] = torso_up_from_quat(quat)
        a["hip_angle"][sl] = self.robot.hip_angles_from_qpos(qpos[:, :n])
        a["knee_angle"][sl] = qpos[:, :n, self.knee_q]
        force = sensordata[:, :n, self.foot_adr]
        a["foot_force"][sl] = force
        a["foot_contact"][sl] = force > 0
        a["power"][sl] = power[:, :n]
        a["cpg_x"][sl] = cpg_x[:, :n]
        a["ctrl"][sl] = ctrl[:, :n]
        a["mode_index"][sl] = mode_index[:, :n]
        a["qpos"][sl] = qpos[:, :n]

    def hold(self, ids: np.ndarray, k0: int, k1: int):
        """A failed simulation keeps its last good sample (power 0) for samples k0 .. k1 - 1."""
        if ids.size == 0 or k1 <= k0:
            return
        for name, arr in self.a.items():
            if name == "t":
                continue
            if k0 == 0:
                arr[ids, k0:k1] = 0
            else:
                arr[ids, k0:k1] = arr[ids, k0 - 1][:, None]
        self.a["power"][ids, k0:k1] = 0.0
        self.a["actuator_power"][ids, k0:k1] = 0.0
        self.a["actuator_force_sq"][ids, k0:k1] = 0.0


_CTRL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL)
_TIME_SPEC = mujoco.mjtState.mjSTATE_TIME

CHUNK_STEPS = 25
"""Control steps per physics call. The network is open loop (it does not read the robot),
so the controls of a chunk are computed ahead exactly and MuJoCo runs the chunk in one
call; every control step is still checked and recorded."""


def _power(force: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Mean over substeps of sum over actuators |force x velocity|, (..., nsteps, sub, nu) -> (..., nsteps)."""
    return np.abs(force * velocity).sum(axis=-1).mean(axis=-1)


def _actuator_stats(force: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per actuator, mean over substeps of the signed power ``force x velocity`` (W) and of
    ``force^2`` (N^2 or (N m)^2): (..., nsteps, sub, nu) -> two (..., nsteps, nu)."""
    return (force * velocity).mean(axis=-2), (force * force).mean(axis=-2)


@dataclasses.dataclass
class _Chunk:
    """What the physics did over one chunk, per simulation and control step."""

    qpos: np.ndarray
    qvel: np.ndarray
    sensordata: np.ndarray
    time: np.ndarray
    power: np.ndarray
    act_power: np.ndarray  # (n, nsteps, nu) signed actuator power, mean over substeps
    act_force_sq: np.ndarray  # (n, nsteps, nu) mean over substeps of force^2
    warn: np.ndarray  # (n, NWARNING) counters at the end of the chunk
    fail_substep: np.ndarray  # (n,) substep at which warnings rose, -1 if none

    @classmethod
    def empty(cls, n, nsteps, m):
        return cls(np.empty((n, nsteps, m.nq)), np.empty((n, nsteps, m.nv)),
                   np.empty((n, nsteps, m.nsensordata)), np.empty((n, nsteps)), np.empty((n, nsteps)),
                   np.empty((n, nsteps, m.nu)), np.empty((n, nsteps, m.nu)),
                   np.zeros((n, NWARNING), dtype=np.int64), np.full(n, -1, dtype=np.int64))


class _SingleBackend:
    """A loop over one MjData per simulation (the reference path)."""

    def __init__(self, plan: _Plan, models=None):
        self.plan = plan
        self.models = list(models) if models is not None else [plan.model] * len(plan.schedules)
        self.datas = []
        for i in range(len(plan.schedules)):
            d = mujoco.MjData(self.models[i])
            d.qpos[:] = plan.qpos0[i]
            d.qvel[:] = plan.qvel0[i]
            d.ctrl[:] = plan.ctrl0[i]
            mujoco.mj_forward(self.models[i], d)
            self.datas.append(d)
        nu = plan.model.nu
        self._f = np.empty((plan.substeps, nu))
        self._v = np.empty((plan.substeps, nu))

    def run(self, ids, ctrl):
        """Advance simulations ``ids`` through ``ctrl`` (len(ids), nsteps, nu); see :class:`_Chunk`."""
        m, sub = self.plan.model, self.plan.substeps
        n, nsteps = len(ids), ctrl.shape[1]
        c = _Chunk.empty(n, nsteps, m)
        f = np.empty((nsteps * sub, m.nu))
        v = np.empty((nsteps * sub, m.nu))
        for j, i in enumerate(ids):
            d = self.datas[i]
            m = self.models[i]
            failed = -1
            for k in range(nsteps):
                d.ctrl[:] = ctrl[j, k]
                for s in range(sub):
                    q = k * sub + s
                    if failed < 0:
                        mujoco.mj_step(m, d)
                        if any(d.warning[w].number for w in range(NWARNING)):
                            failed = q
                            c.warn[j] = [d.warning[w].number for w in range(NWARNING)]
                    f[q] = d.actuator_force
                    v[q] = d.actuator_velocity
                c.qpos[j, k] = d.qpos
                c.qvel[j, k] = d.qvel
                c.sensordata[j, k] = d.sensordata
                c.time[j, k] = d.time
            c.fail_substep[j] = failed
            c.power[j] = _power(f.reshape(nsteps, sub, m.nu), v.reshape(nsteps, sub, m.nu))
            c.act_power[j], c.act_force_sq[j] = _actuator_stats(f.reshape(nsteps, sub, m.nu),
                                                                v.reshape(nsteps, sub, m.nu))
        return c

    def kick(self, i: int, dofs: slice, dv: np.ndarray) -> None:
        """Add ``dv`` to simulation ``i``'s velocity components ``dofs``."""
        self.datas[i].qvel[dofs] += dv

    def velocity(self, i: int) -> np.ndarray:
        return self.datas[i].qvel.copy()

    def get_state(self) -> np.ndarray:
        m, sig = self.plan.model, mujoco.mjtState.mjSTATE_INTEGRATION
        out = np.empty((len(self.datas), mujoco.mj_stateSize(m, sig)))
        for i, d in enumerate(self.datas):
            mujoco.mj_getState(m, d, out[i], sig)
        return out

    def set_state(self, state: np.ndarray) -> None:
        m, sig = self.plan.model, mujoco.mjtState.mjSTATE_INTEGRATION
        for i, d in enumerate(self.datas):
            mujoco.mj_setState(m, d, np.ascontiguousarray(state[i]), sig)
            mujoco.mj_forward(self.models[i], d)



class _BatchBackend:
    """All simulations in one :class:`mujoco.batch.Batch`."""

    def __init__(self, plan: _Plan, nthread: int, models=None):
        self.plan = plan
        n = len(plan.schedules)
        self.b = mujoco.batch.Batch(plan.model if models is None else models[0], n, nthread=nthread)
        if models is not None:
            self.b.set_models(list(models))
        self.b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self.qpos = self.b.bind("qpos")
        self.qvel = self.b.bind("qvel")
        self.ctrl = self.b.bind("ctrl")
        self.time = self.b.bind("time")
        self.qpos[:] = plan.qpos0
        self.qvel[:] = plan.qvel0
        self.ctrl[:] = plan.ctrl0
        self.b.forward()
        self.rec = (_TIME_SPEC, "qpos", "qvel", "sensordata", "actuator_force", "actuator_velocity")
        self._out = {}

    def run(self, ids, ctrl):
        """Advance simulations ``ids`` through ``ctrl`` (len(ids), nsteps, nu) in one rollout."""
        m, sub = self.plan.model, self.plan.substeps
        n, nsteps = len(ids), ctrl.shape[1]
        sel = None if n == self.b.nsim else ids
        control = np.repeat(ctrl, sub, axis=1)
        key = (n, nsteps)
        out = self._out.get(key)
        kw = {} if out is None else {"out": out}
        out = self.b.rollout(nsteps * sub, control, control_spec=_CTRL_SPEC, record=self.rec, ids=sel, **kw)
        self._out[key] = out
        c = _Chunk.empty(n, nsteps, m)
        last = slice(sub - 1, None, sub)
        c.qpos[:] = out["qpos"][:, last]
        c.qvel[:] = out["qvel"][:, last]
        c.sensordata[:] = out["sensordata"][:, last]
        t = out[_TIME_SPEC][..., 0]
        c.time[:] = t[:, last]
        c.power[:] = _power(out["actuator_force"].reshape(n, nsteps, sub, m.nu),
                            out["actuator_velocity"].reshape(n, nsteps, sub, m.nu))
        c.act_power[:], c.act_force_sq[:] = _actuator_stats(out["actuator_force"].reshape(n, nsteps, sub, m.nu),
                                                            out["actuator_velocity"].reshape(n, nsteps, sub, m.nu))
        c.warn[:] = self.b.warning[ids, :, 1]
        # A simulation whose warnings rise stops stepping and repeats its last record: its
        # failing substep is the one before its time stops advancing (or the chunk's last).
        warned = c.warn.sum(axis=1) > 0
        stall = np.diff(t, axis=1) <= 0
        first = np.where(stall.any(axis=1), stall.argmax(axis=1), nsteps * sub - 1)
        c.fail_substep[:] = np.where(warned, first, -1)
        return c

    def kick(self, i: int, dofs: slice, dv: np.ndarray) -> None:
        """Add ``dv`` to simulation ``i``'s velocity components ``dofs`` (between rollouts)."""
        self.qvel[i, dofs] += dv

    def velocity(self, i: int) -> np.ndarray:
        return np.array(self.qvel[i])

    def get_state(self) -> np.ndarray:
        return np.array(self.b.state)

    def set_state(self, state: np.ndarray) -> None:
        self.b.state[:] = state
        self.b.forward()


class Simulation:
    """A physics run of one network per simulation, advanced control step by control step.

    :func:`simulate` is ``Simulation(...).run()`` followed by :meth:`recordings`. The object
    form adds checkpoints: :meth:`checkpoint` captures MuJoCo's ``mjSTATE_INTEGRATION``
    state of every simulation, the network state and the recording so far, and
    :meth:`restore` on a new :class:`Simulation` of the same inputs resumes bit for bit.

    Args: see :func:`simulate`.
    """

    def __init__(self, config: SimConfig, schedules, seeds, batched: bool = True, nthread: int = 0,
                 frequencies=None, models=None, kicks=None):
        schedules = [Schedule.constant(s) if isinstance(s, TransitionMatrix) else s for s in schedules]
        seeds = list(seeds)
        if len(schedules) != len(seeds) or not schedules:
            raise ParameterError(
                f"need one seed per schedule, got {len(schedules)} schedules and {len(seeds)} seeds"
            )
        self.config = config
        self.plan = plan = _plan(config, schedules, seeds)
        self.n, self.T = len(schedules), config.steps
        if models is not None:
            models = list(models)
            if len(models) != self.n or not all(isinstance(m, mujoco.MjModel) for m in models):
                raise ParameterError(f"models must be one MjModel per simulation ({self.n}), got {len(models)}")
            for m in models:
                if (m.nq, m.nv, m.nu, m.nsensordata) != (plan.model.nq, plan.model.nv, plan.model.nu,
                                                          plan.model.nsensordata):
                    raise ParameterError("every per-simulation model needs the layout of the robot's model")
        self.models = models
        self.backend = _BatchBackend(plan, nthread, models) if batched else _SingleBackend(plan, models)
        self._kicks = _check_kicks(kicks, self.n, self.T)
        jnt = plan.model.body_jntadr[plan.robot.layout.torso_id]
        a = int(plan.model.jnt_dofadr[jnt])
        self._free_lin = slice(a, a + 3)
        self.push_time = [[] for _ in range(self.n)]
        self.push_dv = [[] for _ in range(self.n)]
        self.net = CPGNetwork(plan.net_params, [s.entries[0][1] for s in schedules], x0=plan.x0, v0=plan.v0)
        self.rec = _Recorder(plan, self.T)
        self.robot = plan.robot
        self.mapping = config.mapping if config.mapping is not None else plan.robot.mapping
        self._switches = [dict(s.entries) for s in schedules]
        self._switch_steps = sorted({k for s in schedules for k in s.switch_steps() if k > 0})
        self._entry_index = [{st: j for j, (st, _) in enumerate(s.entries)} for s in schedules]
        self.k = 0
        self.mode_index = np.zeros(self.n, dtype=np.int64)
        self.alive = np.ones(self.n, dtype=bool)
        self.failure = [""] * self.n
        self.failure_time = np.full(self.n, np.nan)
        self.prev_time = np.zeros(self.n)
        # smoothed switches: a blend runs from control step blend_k0 over blend_steps steps
        cyc = config.control_hz / config.frequency_hz
        self.blend_steps = max(1, round(config.switch_blend_cycles * cyc)) if config.switch_blend_cycles > 0 else 0
        self.blend_from = np.zeros_like(self.net.coeffs)
        self.blend_to = np.zeros_like(self.net.coeffs)
        self.blend_k0 = np.full(self.n, -1, dtype=np.int64)
        self.cpg_substeps = plan.cpg_substeps
        self._freq = self._frequency_plan(frequencies)

    def _frequency_plan(self, frequencies):
        """Per-simulation gait-frequency schedules: ``{control step: Hz}`` each, or None.

        Without one every simulation runs at ``config.frequency_hz`` exactly as before.
        With one, the RK4 steps per control step are fixed for the whole run by the
        fastest frequency of any schedule (so the network step never exceeds ``cpg.dt``)
        and each network's step is ``control_dt * f * 2 pi / B / substeps`` from the
        entry's control step on: the network's phase is continuous, only its rate changes.
        """
        if frequencies is None:
            return None
        freqs = list(frequencies)
        if len(freqs) != self.n:
            raise ParameterError(f"need one frequency schedule per simulation, got {len(freqs)} for {self.n}")
        out, fmax = [], self.config.frequency_hz
        for i, entries in enumerate(freqs):
            d = {}
            prev = -1
            for step, hz in entries:
                if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or not prev < step < self.T:
                    raise ParameterError(f"frequency schedule {i}: steps must increase within the run, got {step!r}")
                d[int(step)] = number(hz, "frequency_hz", gt=0, le=MAX_FREQUENCY_HZ)
                prev = step
            if 0 not in d:
                raise ParameterError(f"frequency schedule {i} must start at control step 0")
            fmax = max(fmax, *d.values())
            out.append(d)
        per = self.config.control_dt * fmax * self.config.cpg.period
        self.cpg_substeps = max(self.cpg_substeps, math.ceil(per / self.config.cpg.dt - 1e-9))
        if self.cpg_substeps > MAX_CPG_SUBSTEPS:
            raise ParameterError(f"frequency {fmax:g} Hz needs {self.cpg_substeps} RK4 steps per control step "
                                 f"(at most {MAX_CPG_SUBSTEPS})")
        if self.cpg_substeps * self.T > MAX_NETWORK_STEPS:
            raise ParameterError(f"frequency {fmax:g} Hz over {self.config.seconds:g} s needs "
                                 f"{self.cpg_substeps * self.T:.3g} RK4 network steps, at most {MAX_NETWORK_STEPS:.0e}")
        self.net.dt = self.net.dt.copy()
        self.frequency = np.full(self.n, self.config.frequency_hz)
        return out

    def _set_frequency(self, k: int) -> None:
        for i, d in enumerate(self._freq):
            hz = d.get(k)
            if hz is not None:
                self.frequency[i] = hz
                self.net.dt[i, 0] = self.config.control_dt * hz * self.config.cpg.period / self.cpg_substeps

    def _blend(self, k: int) -> None:
        """Coefficients of the networks inside a blend, for control step ``k``."""
        on = np.flatnonzero(self.blend_k0 >= 0)
        if on.size == 0:
            return
        u = (k - self.blend_k0[on] + 1) / self.blend_steps
        done = u >= 1.0
        a, b = self.blend_from[on], self.blend_to[on]
        c = np.where(done[:, None, None], b, a + (b - a) * np.minimum(u, 1.0)[:, None, None])
        self.net.set_coeffs(c, on)
        self.blend_k0[on[done]] = -1

    def _fail(self, i: int, why: str, t: float) -> None:
        self.failure[i] = f"{why} at t = {t:.2f} s"
        self.failure_time[i] = t
        self.alive[i] = False

    def _controls(self, nsteps: int):
        """Network and leg mapping for the next ``nsteps`` control steps (open loop).

        Returns ``(ctrl, cpg_x, mode_index, bad_ctrl, bad_net)``: arrays over
        (simulation, step); ``bad_ctrl`` marks non-finite targets, ``bad_net`` a network
        that is not finite after the step.
        """
        n, nu, dt = self.n, self.plan.model.nu, self.config.control_dt
        net = self.net
        amp, omega = 2 * self.plan.net_params.A, self.plan.net_params.B
        ctrl = np.empty((n, nsteps, nu))
        cpg_x = np.empty((n, nsteps, 4))
        mode = np.empty((n, nsteps), dtype=np.int64)
        bad_ctrl = np.zeros((n, nsteps), dtype=bool)
        bad_net = np.zeros((n, nsteps), dtype=bool)
        for j in range(nsteps):
            k = self.k + j
            if k in self._switch_steps:
                for i in range(n):
                    if k in self._switches[i]:
                        if self.blend_steps and k > 0:
                            self.blend_from[i] = net.coeffs[i]
                            self.blend_to[i] = self._switches[i][k].array
                            self.blend_k0[i] = k
                        else:
                            net.set_modes(self._switches[i][k], ids=[i])
                        self.mode_index[i] = self._entry_index[i][k]
            if self.blend_steps:
                self._blend(k)
            if self._freq is not None:
                self._set_frequency(k)
            hip, knee = leg_targets(self.mapping, net.outputs, net.velocities, amp, omega, _ramp(k * dt, self.config.ramp_s))
            c = self.robot.ctrl(hip, knee)
            # MuJoCo zeroes every control on a NaN and clamps an infinite one silently (and
            # so does the ctrlrange clip in robot.ctrl): refuse both, before clipping.
            bad = ~(np.isfinite(hip).all(axis=1) & np.isfinite(knee).all(axis=1) & np.isfinite(c).all(axis=1))
            if bad.any():
                c[bad] = self.robot.neutral_ctrl()  # never handed to MuJoCo; the run has failed
            ctrl[:, j] = c
            bad_ctrl[:, j] = bad
            cpg_x[:, j] = net.outputs
            mode[:, j] = self.mode_index
            net.step(self.cpg_substeps)
            bad_net[:, j] = ~net.check_finite()
        return ctrl, cpg_x, mode, bad_ctrl, bad_net

    def _advance(self, nsteps: int) -> None:
        """``nsteps`` control steps: controls, one physics call, checks of every step, record."""
        k0, dt, sub = self.k, self.config.control_dt, self.plan.substeps
        ctrl, cpg_x, mode, bad_ctrl, bad_net = self._controls(nsteps)
        self.rec.a["t"][k0:k0 + nsteps] = (np.arange(k0, k0 + nsteps) + 1) * dt
        dead_before = np.flatnonzero(~self.alive)
        ids = np.flatnonzero(self.alive)
        if ids.size:
            c = self.backend.run(ids, ctrl[ids])
            finite = (np.isfinite(c.qpos).all(axis=2) & np.isfinite(c.qvel).all(axis=2)
                      & np.isfinite(c.sensordata).all(axis=2) & np.isfinite(c.power))
            prev = np.concatenate([self.prev_time[ids, None], c.time[:, :-1]], axis=1)
            stalled = ~(c.time > prev)
            INF = nsteps + 1
            # first bad sample of each simulation, by cause, in the order they are checked
            def first(mask):
                return np.where(mask.any(axis=1), mask.argmax(axis=1), INF)

            j_ctrl = first(bad_ctrl[ids])
            j_warn = np.where(c.fail_substep >= 0, c.fail_substep // sub, INF)
            j_phys = first(~finite | stalled)
            j_net = first(bad_net[ids]) + 1  # the step was good; the network broke after it
            j_net = np.where(j_net > nsteps, INF, j_net)
            bad_from = np.minimum.reduce([j_ctrl, j_warn, j_phys, j_net])
            keep = np.minimum(bad_from, nsteps)
            full = keep == nsteps
            if full.any():
                f = np.flatnonzero(full)
                self.rec.store(k0, ids[f], nsteps, c.qpos[f], c.sensordata[f], c.power[f], cpg_x[ids[f]],
                               ctrl[ids[f]], mode[ids[f]], c.act_power[f], c.act_force_sq[f])
                self.prev_time[ids[f]] = c.time[f, -1]
            for jj in np.flatnonzero(~full):
                i, b = ids[jj], int(keep[jj])
                if b:
                    self.rec.store(k0, ids[[jj]], b, c.qpos[[jj]], c.sensordata[[jj]], c.power[[jj]],
                                   cpg_x[[i]], ctrl[[i]], mode[[i]], c.act_power[[jj]], c.act_force_sq[[jj]])
                self.rec.hold(np.array([i]), k0 + b, k0 + nsteps)
                t_fail = (k0 + b + (0 if b == j_net[jj] else 1)) * dt
                if b == j_net[jj]:  # the root cause when its NaN controls follow at once
                    why = "CPG network diverged"
                elif b == j_ctrl[jj]:
                    why = "non-finite control"
                elif b == j_warn[jj]:
                    names = [_WARNING_NAMES[w] for w in np.flatnonzero(c.warn[jj])]
                    why = f"MuJoCo warning {', '.join(names)} (state diverged and was reset)"
                elif b == j_phys[jj]:
                    why = "non-finite physics state" if not finite[jj, b] else "simulation time did not advance"
                self._fail(i, why, t_fail)
        self.rec.hold(dead_before, k0, k0 + nsteps)
        self.k += nsteps

    def run(self, until: int | None = None, progress=None) -> "Simulation":
        """Advance to control step ``until`` (default: the end of the run)."""
        until = self.T if until is None else int(until)
        if not self.k <= until <= self.T:
            raise ParameterError(f"cannot run from step {self.k} to step {until} (run has {self.T})")
        kick_steps = sorted({k for ks in self._kicks for k, _ in ks})
        while self.k < until:
            nxt = next((k for k in kick_steps if k > self.k), None)
            stop = until if nxt is None else min(until, nxt)
            self._advance(min(CHUNK_STEPS, stop - self.k))
            if self.k in kick_steps:
                self._apply_kicks(self.k)
            if progress is not None:
                progress(self.k, self.T)
        return self

    def _apply_kicks(self, k: int) -> None:
        """The velocity kicks due after control step ``k``: free-joint linear velocity += dv."""
        for i, ks in enumerate(self._kicks):
            for kk, dv in ks:
                if kk == k and self.alive[i]:
                    self.backend.kick(i, self._free_lin, dv)
                    self.push_time[i].append(k * self.config.control_dt)
                    self.push_dv[i].append(np.array(dv, dtype=float))

    def torso_velocity(self) -> np.ndarray:
        """Current linear velocity of every simulation's free joint, world frame, (n, 3), m/s."""
        return np.array([self.backend.velocity(i)[self._free_lin] for i in range(self.n)])

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict:
        """Everything needed to resume: physics and network state, flags, the recording so far."""
        ns = self.net.get_state()
        return {
            "k": np.int64(self.k),
            "physics": self.backend.get_state(),
            "net_x": ns.x, "net_v": ns.v, "net_coeffs": ns.coeffs, "net_steps": ns.steps,
            "mode_index": self.mode_index.copy(), "alive": self.alive.copy(),
            "failure": np.array(self.failure), "failure_time": self.failure_time.copy(),
            "prev_time": self.prev_time.copy(),
            "blend_from": self.blend_from.copy(), "blend_to": self.blend_to.copy(),
            "blend_k0": self.blend_k0.copy(), "net_dt": self.net.dt.copy(),
            **{f"rec_{name}": arr.copy() for name, arr in self.rec.a.items()},
        }

    def restore(self, ckpt: dict) -> "Simulation":
        """Resume from :meth:`checkpoint` (taken on a simulation of the same inputs)."""
        if ckpt["physics"].shape[0] != self.n or ckpt["rec_t"].shape[0] != self.T:
            raise ParameterError("checkpoint does not match this simulation's size")
        self.k = int(ckpt["k"])
        self.backend.set_state(ckpt["physics"])
        self.net.set_state(NetworkState(ckpt["net_x"], ckpt["net_v"], ckpt["net_coeffs"], ckpt["net_steps"]))
        self.mode_index[:] = ckpt["mode_index"]
        self.alive[:] = ckpt["alive"]
        self.failure = [str(x) for x in ckpt["failure"]]
        self.failure_time[:] = ckpt["failure_time"]
        self.prev_time[:] = ckpt["prev_time"]
        if "net_dt" in ckpt:
            self.net.dt = np.array(ckpt["net_dt"])
        if "blend_k0" in ckpt:
            self.blend_from[:] = ckpt["blend_from"]
            self.blend_to[:] = ckpt["blend_to"]
            self.blend_k0[:] = ckpt["blend_k0"]
        for name, arr in self.rec.a.items():
            arr[...] = ckpt[f"rec_{name}"]
        return self

    def save_checkpoint(self, path) -> None:
        """Write :meth:`checkpoint` to an npz file, atomically."""
        io.save_npz(path, **self.checkpoint())

    def recordings(self) -> list[Recording]:
        """One :class:`~cpg_mj.sim.recording.Recording` per simulation (see :func:`simulate`)."""
        plan, rec = self.plan, self.rec
        mass = float(np.sum(plan.model.body_mass))
        out = []
        for i in range(self.n):
            arrays = {name: arr[i] for name, arr in rec.a.items() if name != "t"}
            out.append(Recording(
                t=rec.a["t"].copy(),
                **arrays,
                mass=mass,
                failure=self.failure[i],
                failure_time=float(self.failure_time[i]),
                seed=int(plan.seeds[i]),
                schedule=str(plan.schedules[i]),
                robot=plan.robot.name,
                frequency_hz=self.config.frequency_hz,
                standing_height=plan.robot.standing_height,
                hip_height=plan.robot.hip_height,
                control_dt=self.config.control_dt,
                **({"push_time_s": np.array(self.push_time[i], dtype=float),
                    "push_dv_mps": np.array(self.push_dv[i], dtype=float).reshape(-1, 3)}
                   if self._kicks[i] else {}),
            ))
        return out


def _check_kicks(kicks, n: int, steps: int) -> list[list[tuple[int, np.ndarray]]]:
    """Per simulation, a list of ``(control_step, dv (3,))`` velocity kicks (checked)."""
    if kicks is None:
        return [[] for _ in range(n)]
    kicks = list(kicks)
    if len(kicks) != n:
        raise ParameterError(f"kicks must give one list per simulation ({n}), got {len(kicks)}")
    out = []
    for ks in kicks:
        row = []
        for item in ks or ():
            k, dv = item
            dv = np.asarray(dv, dtype=float)
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 < k < steps:
                raise ParameterError(f"a kick's control step must be an integer in (0, {steps}), got {k!r}")
            if dv.shape != (3,) or not np.all(np.isfinite(dv)):
                raise ParameterError(f"a kick's dv must be 3 finite numbers (m/s), got {dv!r}")
            row.append((int(k), dv))
        out.append(row)
    return out


def simulate(
    config: SimConfig,
    schedules: Sequence[Schedule | TransitionMatrix],
    seeds: Sequence[int],
    batched: bool = True,
    nthread: int = 0,
    progress=None,
    frequencies=None,
    models=None,
    kicks=None,
) -> list[Recording]:
    """Run one physics simulation per (schedule, seed) pair.

    Args:
        config: the run's settings (robot, duration, frequency, mapping, parameters).
        schedules: one schedule (or a single mode) per simulation.
        seeds: one seed per simulation; it perturbs the joint angles and the network state.
        batched: use :class:`mujoco.batch.Batch` (default) or a loop over MjData.
        nthread: batch threads (0: all cores).
        progress: optional callable ``progress(done_steps, total_steps)``.
        frequencies: optional gait-frequency schedule per simulation, a list of
            ``(control step, Hz)`` entries starting at step 0 (see
            :meth:`Simulation._frequency_plan`); ``None``: ``config.frequency_hz`` throughout.
            Recordings keep ``config.frequency_hz`` as their ``frequency_hz``: the schedule
            is the caller's to keep beside them.
        models: optional compiled model per simulation (the robot's model with other
            physical parameters: friction, masses, gravity, a heightfield; the same
            layout), run through ``Batch.set_models``; ``None``: the config's model.
        kicks: optional per simulation list of ``(control_step, dv)``: after that many
            control steps the torso's free-joint linear velocity (world frame) changes by
            ``dv`` (3,) m/s; recorded as ``push_time_s`` / ``push_dv_mps``.

    Returns:
        One :class:`~cpg_mj.sim.recording.Recording` per simulation: the arrays of
        :data:`RECORD_FIELDS` (``t`` is (T,), the others (T, ...)), and ``mass`` (kg),
        ``failure`` ('' or the reason), ``failure_time`` (s or NaN), ``seed``,
        ``schedule`` (text), ``robot``, ``frequency_hz``, ``standing_height``,
        ``hip_height``, ``control_dt``.
    """
    return Simulation(config, schedules, seeds, batched, nthread, frequencies, models=models,
                      kicks=kicks).run(progress=progress).recordings()


def save_recording(path, rec) -> None:
    """Write a recording as the ``simulate`` npz format (atomically)."""
    io.save_recording(path, Recording.from_mapping(rec))
