"""The inner loop of a simulation: per-step recording, and the two backends that advance
MuJoCo (a plain :class:`mujoco.MjData`, or a :class:`mujoco.batch.Batch`); both give
identical arrays for the same inputs."""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import mujoco
import mujoco.batch
import numpy as np

from cpg_mj.network.cpg import limit_cycle_states
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule
from cpg_mj.robots.spec import RobotSpec, torso_up_from_quat
from cpg_mj.sim import kernels
from cpg_mj.sim.config import NWARNING, SimConfig
from cpg_mj.util.errors import ParameterError


@dataclasses.dataclass
class RunPlan:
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


def check_kicks(kicks, n: int, steps: int) -> list[list[tuple[int, np.ndarray]]]:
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


def check_run(config: SimConfig) -> tuple[RobotSpec, mujoco.MjModel, int]:
    """What only the robot's model can tell about a config, checked before any work.

    Loads the robot, applies the physics overrides, and checks that the control period is
    a whole number of model timesteps and the network step fits the control rate.

    Returns:
        ``(robot, model, substeps)``: physics steps per control step.

    Raises:
        ParameterError, ModelError: with a one-line reason.
    """
    robot = config.robot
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


def plan_runs(config: SimConfig, schedules: Sequence[Schedule], seeds: Sequence[int]) -> RunPlan:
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
    return RunPlan(robot, model, substeps, net_params, cpg_substeps, list(schedules), list(seeds),
                 qpos0, qvel0, ctrl0, x0, v0, free_qpos, hinge_qpos)


def ramps(steps: int, dt: float, ramp_s: float) -> np.ndarray:
    """The motion's scale at control steps ``0 .. steps - 1`` of ``dt`` s, (steps,): a
    smoothstep from 0 to 1 over ``ramp_s`` seconds (1 throughout when ``ramp_s <= 0``)."""
    t = np.arange(steps) * dt
    if ramp_s <= 0:
        return np.ones(steps)
    u = t / ramp_s
    return np.where(t >= ramp_s, 1.0, u * u * (3.0 - 2.0 * u))


class Recorder:
    """Preallocated per-sample arrays for nsim simulations."""

    def __init__(self, plan: RunPlan, steps: int):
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
        self.hip_neutral = np.asarray(plan.robot.hip_neutral, dtype=float)

    def store(self, k0: int, ids: np.ndarray, n: int, qpos, sensordata, power, cpg_x, ctrl, mode_index,
              act_power=None, act_force_sq=None):
        """Samples ``k0 .. k0 + n - 1`` of simulations ``ids`` (arrays (len(ids), n, ...)).
        (Compiled, a whole good chunk is stored by :func:`cpg_mj.sim.kernels.check_and_store`.)"""
        a, f = self.a, self.f
        if len(ids) == len(self.p.schedules):  # every simulation (ids is sorted, unique): a slice
            sl = (slice(None), slice(k0, k0 + n))
        else:
            sl = (ids[:, None], np.arange(k0, k0 + n)[None, :])
        a["actuator_power"][sl] = act_power[:, :n]
        a["actuator_force_sq"][sl] = act_force_sq[:, :n]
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


CTRL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL)
STATE_SPEC = int(mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)
"""The state a rollout records after each substep, as one vector: time, qpos, qvel."""
BATCH_RECORD = (STATE_SPEC, "sensordata", "actuator_force", "actuator_velocity")
"""What the batch backend's rollouts record after each substep."""


CHUNK_STEPS = 100
"""Control steps per physics call (1 s at 100 Hz). The network is open loop (it does not
read the robot), so the controls of a chunk are computed ahead exactly and MuJoCo runs the
chunk in one call; every control step is still checked and recorded. The numbers do not
depend on it (a run advanced in pieces of any length is the same run); fewer, longer calls
cost less around each one (``cpg-mj bench``'s pipeline / limit)."""


def power_stats(force: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What a chunk records of the actuators, from (..., nsteps, sub, nu) arrays of force
    and velocity: the joint power (mean over substeps of the sum over actuators of
    ``|force x velocity|``, (..., nsteps)), and per actuator the mean over substeps of the
    signed power ``force x velocity`` (W) and of ``force^2`` (N^2 or (N m)^2), (..., nsteps, nu).

    Every sum is written out in its order (:func:`pairwise_sum` over actuators and then
    over substeps, a running sum over substeps per actuator, each from +0.0), which is the
    order numpy's ``sum`` and ``mean`` take on these arrays; so the compiled
    :func:`cpg_mj.sim.kernels.power_stats` matches it bit for bit whatever numpy's
    reductions do."""
    fv = force * velocity
    sub = force.shape[-2]
    power = pairwise_sum(pairwise_sum(np.abs(fv))) / sub
    act_power = np.zeros(fv.shape[:-2] + fv.shape[-1:])
    act_force_sq = np.zeros_like(act_power)
    for s in range(sub):
        act_power = act_power + fv[..., s, :]
        act_force_sq = act_force_sq + force[..., s, :] * force[..., s, :]
    return power, act_power / sub, act_force_sq / sub


def pairwise_sum(x: np.ndarray) -> np.ndarray:
    """The sum over the last axis in pairwise order, from +0.0: fewer than 8 terms in turn;
    up to 128, eight running sums over blocks of 8 combined as ``((r0 + r1) + (r2 + r3)) +
    ((r4 + r5) + (r6 + r7))``, then the rest in turn; more, the two halves (the first a
    multiple of 8) summed so and added. It is numpy's summation of a contiguous axis."""
    n = x.shape[-1]
    if n > 128:
        h = n // 2 - (n // 2) % 8
        return pairwise_sum(x[..., :h]) + pairwise_sum(x[..., h:])
    res = np.zeros(x.shape[:-1])
    if n < 8:
        for i in range(n):
            res = res + x[..., i]
        return res
    r = [x[..., j] for j in range(8)]
    i = 8
    while i < n - n % 8:
        r = [r[j] + x[..., i + j] for j in range(8)]
        i += 8
    res = res + (((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7])))
    for k in range(i, n):
        res = res + x[..., k]
    return res


@dataclasses.dataclass
class Chunk:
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


class SingleBackend:
    """A loop over one MjData per simulation (the reference path)."""

    def __init__(self, plan: RunPlan, models=None):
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
        """Advance simulations ``ids`` through ``ctrl`` (len(ids), nsteps, nu); see :class:`Chunk`."""
        m, sub = self.plan.model, self.plan.substeps
        n, nsteps = len(ids), ctrl.shape[1]
        c = Chunk.empty(n, nsteps, m)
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
            c.power[j], c.act_power[j], c.act_force_sq[j] = power_stats(f.reshape(nsteps, sub, m.nu),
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



class BatchBackend:
    """All simulations in one :class:`mujoco.batch.Batch`."""

    def __init__(self, plan: RunPlan, nthread: int, models=None):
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
        self._calls = {}  # (n, nsteps) -> its _RolloutCall
        self._kernels = kernels.available() and max(plan.model.nu, plan.substeps) <= kernels.MAX_SUM

    def run(self, ids, ctrl):
        """Advance simulations ``ids`` through ``ctrl`` (len(ids), nsteps, nu) in one rollout."""
        n, nsteps = len(ids), ctrl.shape[1]
        call = self._calls.get((n, nsteps))
        if call is None:
            # simulations only stop: a call of more of them than this one is not made again
            self._calls = {key: c for key, c in self._calls.items() if key[0] <= n}
            call = self._calls[(n, nsteps)] = _RolloutCall(self, n, nsteps)
        return call(ids, ctrl)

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


class _RolloutCall:
    """One shape of :meth:`BatchBackend.run` (its simulations' number and its control steps):
    the rollout's buffers, made once and written by every call of that shape, and the
    :class:`Chunk` of views into them it returns. A closed loop calls the physics once per
    control step, so what a call costs around MuJoCo's stepping is paid every step.

    MuJoCo is called through :class:`mujoco.batch.Batch`'s compiled rollout with the record
    list made once (:func:`rollout`). Either way the numbers are the same
    (``tests/test_sim_kernels.py``)."""

    def __init__(self, backend: "BatchBackend", n: int, nsteps: int):
        m, sub = backend.plan.model, backend.plan.substeps
        self.b, self.every, self.sub, self.nsteps = backend.b, n == backend.b.nsim, sub, nsteps
        self.control = np.empty((n, nsteps * sub, m.nu))
        self.control_steps = self.control.reshape(n, nsteps, sub, m.nu)  # the same memory, by control step
        self.out = record_buffers(m, n, nsteps * sub)
        self.records = direct_records(self.b, self.out)
        last = slice(sub - 1, None, sub)
        state = self.out[STATE_SPEC]
        self.t = state[..., 0]
        self.power = (np.empty((n, nsteps)), np.empty((n, nsteps, m.nu)), np.empty((n, nsteps, m.nu)))
        self.force = self.out["actuator_force"].reshape(n, nsteps, sub, m.nu)
        self.velocity = self.out["actuator_velocity"].reshape(n, nsteps, sub, m.nu)
        self.kernel = backend._kernels
        self.warning = backend.b.warning  # live: MuJoCo writes the counters in place
        self.rows = np.arange(n, dtype=np.int32)
        self.chunk = Chunk(state[:, last, 1:1 + m.nq], state[:, last, 1 + m.nq:1 + m.nq + m.nv],
                           self.out["sensordata"][:, last], self.t[:, last], *self.power,
                           np.zeros((n, NWARNING), dtype=np.int64), np.full(n, -1, dtype=np.int64))

    def __call__(self, ids, ctrl) -> Chunk:
        nsteps, sub = self.nsteps, self.sub
        self.control_steps[:] = ctrl[:, :, None, :]  # each step's control, every substep
        sel = None if self.every else np.asarray(ids, dtype=np.int32)
        rollout(self.b, nsteps * sub, self.control, self.out, sel, self.records)
        c = self.chunk
        if self.kernel:
            kernels.power_stats(self.force, self.velocity, out=self.power)
        else:
            c.power[:], c.act_power[:], c.act_force_sq[:] = power_stats(self.force, self.velocity)
        if self.kernel:
            raised = kernels.warnings(self.warning, self.rows if sel is None else sel, c.warn, c.fail_substep)
        else:
            c.warn[:] = self.warning[:, :, 1] if sel is None else self.warning[sel, :, 1]
            c.fail_substep[:] = -1
            raised = c.warn.any()
        # A simulation whose warnings rise stops stepping and repeats its last record: its
        # failing substep is the one before its time stops advancing (or the chunk's last).
        if raised:
            warned = c.warn.sum(axis=1) > 0
            stall = np.diff(self.t, axis=1) <= 0
            first = np.where(stall.any(axis=1), stall.argmax(axis=1), nsteps * sub - 1)
            c.fail_substep[:] = np.where(warned, first, -1)
        return c


def record_buffers(model, n: int, nstep: int) -> dict:
    """Buffers for what a rollout of ``nstep`` substeps of ``n`` simulations records
    (:data:`BATCH_RECORD`), by record item."""
    size = {STATE_SPEC: mujoco.mj_stateSize(model, STATE_SPEC), "sensordata": model.nsensordata,
            "actuator_force": model.nu, "actuator_velocity": model.nu}
    return {k: np.empty((n, nstep, size[k])) for k in BATCH_RECORD}


def direct_records(b, out: dict):
    """The record list batch ``b``'s compiled rollout takes for the buffers ``out``, when
    this MuJoCo's ``Batch`` has that call and its check (:func:`direct`); else None."""
    return [(None, k, v) if isinstance(k, int) else (k, 0, v) for k, v in out.items()] if direct(b) else None


def direct(b) -> bool:
    """Whether batch ``b``'s compiled rollout can be called directly: this MuJoCo's ``Batch``
    has it and its check."""
    return callable(getattr(getattr(b, "_b", None), "rollout", None)) and callable(getattr(b, "_check", None))


def rollout(b, nstep: int, control: np.ndarray, out: dict, sel=None, records=None) -> None:
    """``nstep`` substeps of batch ``b`` (simulations ``sel``, int32, or None for all) through
    ``control`` (n, nstep, nu), recorded into ``out``: through the compiled rollout with
    ``records`` (:func:`direct_records`), as ``Batch.rollout`` calls it after checking and
    laying out its arguments, and raising its errors as it does; or, with ``records``
    None, through ``Batch.rollout``."""
    if records is not None:
        b._check(sel, b._b.rollout(sel, nstep, control, CTRL_SPEC, records))
    else:
        b.rollout(nstep, control, control_spec=CTRL_SPEC, record=tuple(out), ids=sel, out=out)
