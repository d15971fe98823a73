"""The per-step work around MuJoCo's call, compiled: leg mapping to controls, checks, record.

A closed loop calls MuJoCo once per control step, so everything around that call runs
once per step too: the leg mapping and the controls (:func:`~cpg_mj.robots.legs.leg_targets`,
:meth:`~cpg_mj.robots.spec.RobotSpec.ctrl`), the checks of every sample
(:meth:`Simulation._advance <cpg_mj.sim.simulation.Simulation._advance>`) and the record
(:meth:`Recorder.store <cpg_mj.sim.backends.Recorder.store>`). In numpy these are some
hundred array operations of a microsecond or more each on arrays of a few hundred
numbers; compiled they are a few calls.

Each function here has its numpy reference named in its docstring, which stays the
readable definition and runs when the kernels are off (:mod:`cpg_mj.util.jit`); both give
the same numbers bit for bit (``tests/test_sim_kernels.py``). The transcendental
functions stay numpy calls in both (:func:`controls`).
"""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.robots.legs import SHAPE_CODES, SWING_CENTRE
from cpg_mj.util import jit

TWO_PI = 2.0 * np.pi
SINE, WARPED, LINEAR = SHAPE_CODES["sine"], SHAPE_CODES["warped"], SHAPE_CODES["linear"]

MAX_SUM = 128
"""The most actuators and substeps :func:`power_stats` sums (one block of numpy's pairwise
summation); more run the numpy reference."""


def available() -> bool:
    """Whether the compiled kernels run (see :mod:`cpg_mj.util.jit`)."""
    return jit.enabled()


class ControlsWork:
    """The arrays :func:`controls` computes into for a chunk of ``T`` steps of ``n``
    simulations of ``nu`` actuators, made once and reused by a caller that computes and
    uses one chunk at a time (a closed loop's control steps)."""

    def __init__(self, T: int, n: int, nu: int):
        self.nvo, self.theta, self.radius = (np.empty((T, n, 4)) for _ in range(3))
        self.args, self.cosines = np.empty((2, T, n, 4)), np.empty((2, T, n, 4))
        self.inside = np.empty((T, n, 4), dtype=np.bool_)
        self.linear = np.empty((T, n, 4))
        self.ctrl = np.empty((n, T, nu))
        self.bad = np.empty((n, T), dtype=np.bool_)


def controls(mapping, x, v, amplitude: float, omega: float, ramps, turn_factor, layout, radius_cap=None,
             work: ControlsWork | None = None):
    """Controls and refusals of a chunk: ``leg_targets`` then ``RobotSpec.ctrl``, compiled.

    Args:
        mapping: the :class:`~cpg_mj.robots.legs.MappingBatch` of the ``n`` simulations.
        x, v: CPG outputs and derivatives, (T, n, 4).
        amplitude, omega: the CPG's ``2A`` and ``B``.
        ramps: (T,) ramp of each step.
        turn_factor: (n, 4) hip scale of each simulation's turn, or None for no turn.
        layout: the robot's :class:`~cpg_mj.robots.spec.RobotLayout`.
        radius_cap: the largest normalised radius the warped and linear hips follow
            (``leg_targets``' ``radius_cap``; None: any).
        work: a :class:`ControlsWork` of this chunk's shape to compute into (the arrays
            returned are then its own, overwritten by the next call), or None for new ones.

    Returns:
        ``(ctrl, bad)``: (n, T, nu) controls, and (n, T) which steps have a non-finite hip
        or knee target (their controls are the neutral ones, never handed to MuJoCo).
    """
    T, n, _ = x.shape
    w = work or ControlsWork(T, n, layout.nu)
    nvo = np.divide(v, -omega, out=w.nvo)  # -(v / omega) bit for bit: the sign of a quotient is exact
    theta = np.arctan2(nvo, x, out=w.theta)
    ha, kl, duty, shape = mapping.columns
    linear = w.linear if mapping.has_linear else w.args[0, :1, :1]  # read only where linear
    jit.compiled(_leg_phases)(theta, duty, shape, w.args, w.inside, linear)
    cosines = np.cos(w.args, out=w.cosines)
    radius = np.hypot(x, nvo, out=w.radius)  # hypot ignores its arguments' signs
    turn = turn_factor is not None  # without a turn, any (n, 4) array stands in: the kernel does not read it
    cap = -1.0 if radius_cap is None else float(radius_cap)
    jit.compiled(_leg_ctrl)(x, cosines, w.inside, radius, float(amplitude), cap, linear, ramps, ha, kl, shape,
                            turn_factor if turn else cosines[0, 0], turn, layout.neutral, layout.hip_ids,
                            layout.knee_ids, layout.hip_sign, layout.knee_sign, layout.lo, layout.hi, w.ctrl, w.bad)
    return w.ctrl, w.bad


def _leg_phases(theta, duty, shape, args, inside, linear):  # pragma: no cover - compiled
    """From ``theta = arctan2(-v / omega, x)``: the arguments of the hip's and the knee
    window's cosines, ``args`` (2, T, n, 4), where the knee window is open, ``inside``,
    and the linear hip ``linear`` (T, n, 4) of the simulations of that shape; as
    ``oscillator_phase``, ``warped_phase``, ``linear_hip`` and ``lift_window``."""
    T, n, m = theta.shape
    for t in range(T):
        for i in range(n):
            d = duty[i]
            for j in range(m):
                phase = np.mod(theta[t, i, j] / TWO_PI, 1.0)
                if shape[i] != SINE:
                    phi = np.mod(phase, 1.0)
                    if phi < d:
                        psi = 0.5 * phi / d
                    else:
                        psi = 0.5 + 0.5 * (phi - d) / (1.0 - d)
                    args[0, t, i, j] = TWO_PI * psi
                    if shape[i] == LINEAR:
                        if phi < d:
                            p = 1.0 - 2.0 * (phi / d)
                        else:
                            u = (phi - d) / (1.0 - d)
                            p = ((-4.0 * u + 6.0) * u) * u - 1.0 + (-2.0 * (1.0 - d) / d) * (((2.0 * u - 3.0) * u
                                                                                              + 1.0) * u)
                        linear[t, i, j] = p
                    w = 1.0 - 0.5
                    s = np.mod(psi - SWING_CENTRE + 0.5, 1.0) - 0.5
                else:
                    args[0, t, i, j] = 0.0
                    w = 1.0 - d
                    s = np.mod(phase - SWING_CENTRE + 0.5, 1.0) - 0.5
                inside[t, i, j] = abs(s) < 0.5 * w
                args[1, t, i, j] = TWO_PI * s / w


def _leg_ctrl(x, cosines, inside, hypot, amplitude, cap, linear, ramp, hip_amplitude, knee_lift, shape, turn_factor,
              turn, neutral, hip_ids, knee_ids, hip_sign, knee_sign, lo, hi, ctrl, bad):  # pragma: no cover - compiled
    """Hip and knee targets (``leg_targets``), the turn, and the clipped controls
    (``RobotSpec.ctrl``) into ``ctrl`` (n, T, nu); ``bad`` (n, T) a non-finite target.
    The radius is ``hypot / amplitude``, capped at ``cap`` when ``cap >= 0`` (as
    ``np.minimum``: a NaN radius stays NaN)."""
    T, n, m = x.shape
    nu = neutral.shape[0]
    hip = np.empty(m)
    knee = np.empty(m)
    for t in range(T):
        r = ramp[t]
        for i in range(n):
            finite = True
            for j in range(m):
                if shape[i] != SINE:
                    rad = hypot[t, i, j] / amplitude
                    if cap >= 0.0 and not rad <= cap:
                        rad = rad if math.isnan(rad) else cap
                if shape[i] == WARPED:
                    h = hip_amplitude[i] * r * rad * cosines[0, t, i, j]
                elif shape[i] == LINEAR:
                    h = hip_amplitude[i] * r * rad * linear[t, i, j]
                else:
                    h = (hip_amplitude[i] / amplitude) * r * x[t, i, j]
                window = 0.5 * (1.0 + cosines[1, t, i, j]) if inside[t, i, j] else 0.0
                k = knee_lift[i] * r * window
                if turn:
                    h = h * turn_factor[i, j]
                hip[j] = h
                knee[j] = k
                finite = finite and math.isfinite(h) and math.isfinite(k)
            for a in range(nu):
                ctrl[i, t, a] = neutral[a]
            if not finite:  # never handed to MuJoCo: the run has failed
                bad[i, t] = True
                continue
            bad[i, t] = False
            for j in range(m):
                ctrl[i, t, hip_ids[j]] = ctrl[i, t, hip_ids[j]] + hip_sign[j] * hip[j]
                ctrl[i, t, knee_ids[j]] = ctrl[i, t, knee_ids[j]] + knee_sign[j] * knee[j]
            for a in range(nu):
                c = ctrl[i, t, a]
                c = c if c > lo[a] else lo[a]
                ctrl[i, t, a] = c if c < hi[a] else hi[a]


def check_and_store(rec, k0: int, rows, c, cpg_x, ctrl, mode_index, bad_ctrl, bad_net, prev_time, finite,
                    stalled) -> bool:
    """The checks of a chunk and, when every sample passes, its record, in one call: the
    fast path of :meth:`Simulation._advance <cpg_mj.sim.simulation.Simulation._advance>`.

    Fills ``finite`` and ``stalled`` (len(rows), nsteps) as its numpy checks do (every
    state, sensor and power value finite; the time advanced past the sample before,
    ``prev_time`` of simulation ``rows[r]`` for the first). When every sample is finite
    and advanced, no control or network is bad (``bad_ctrl``, ``bad_net`` over all
    simulations) and MuJoCo warned of none (``c.fail_substep``), it stores the chunk as
    :meth:`Recorder.store <cpg_mj.sim.backends.Recorder.store>` does, sets ``prev_time``
    of those simulations to their last sample's time and returns True; otherwise it stores
    nothing and returns False.
    """
    return jit.compiled(_check_and_store)(
        int(k0), rows, c.qpos, c.qvel, c.sensordata, c.power, c.time, c.fail_substep, c.act_power, c.act_force_sq,
        cpg_x, ctrl, mode_index, bad_ctrl, bad_net, prev_time, finite, stalled, *_record_args(rec))


def _record_args(rec) -> tuple:
    """What :func:`_check_and_store` takes of a recorder: its layout and its arrays (kept
    on the recorder: the arrays are made once per run)."""
    args = getattr(rec, "_kernel_args", None)
    if args is None:
        a, lay = rec.a, rec.robot.layout
        args = rec._kernel_args = (
            int(rec.f), lay.knee_qpos, lay.hip_qpos, lay.hip_sign, rec.hip_neutral, lay.foot_adr,
            a["actuator_power"], a["actuator_force_sq"], a["torso_pos"], a["torso_quat"], a["torso_up"],
            a["hip_angle"], a["knee_angle"], a["foot_force"], a["foot_contact"], a["power"], a["cpg_x"], a["ctrl"],
            a["mode_index"], a["qpos"])
    return args


def _check_and_store(k0, rows, qpos, qvel, sensordata, power, time, fail_substep, act_power, act_force_sq,
                     cpg_x, ctrl, mode_index, bad_ctrl, bad_net, prev_time, finite, stalled,
                     f, knee_q, hip_q, hip_sign, hip_neutral, foot_adr,
                     o_act_power, o_act_force_sq, o_torso_pos, o_torso_quat, o_torso_up, o_hip, o_knee, o_foot_force,
                     o_contact, o_power, o_cpg_x, o_ctrl, o_mode, o_qpos):  # pragma: no cover - compiled
    m, T = power.shape
    good = True
    for r in range(m):
        i = rows[r]
        prev = prev_time[i]
        good = good and fail_substep[r] < 0
        for t in range(T):
            ok = math.isfinite(power[r, t])
            for a in range(qpos.shape[2]):
                ok = ok and math.isfinite(qpos[r, t, a])
            for a in range(qvel.shape[2]):
                ok = ok and math.isfinite(qvel[r, t, a])
            for a in range(sensordata.shape[2]):
                ok = ok and math.isfinite(sensordata[r, t, a])
            now = time[r, t]
            st = not now > prev
            prev = now
            finite[r, t] = ok
            stalled[r, t] = st
            good = good and ok and not st and not bad_ctrl[i, t] and not bad_net[i, t]
    if not good:
        return False
    for r in range(m):
        i = rows[r]
        for t in range(T):
            k = k0 + t
            o_act_power[i, k, :] = act_power[r, t, :]
            o_act_force_sq[i, k, :] = act_force_sq[r, t, :]
            o_torso_pos[i, k, :] = qpos[r, t, f:f + 3]
            o_torso_quat[i, k, :] = qpos[r, t, f + 3:f + 7]
            q1, q2 = qpos[r, t, f + 4], qpos[r, t, f + 5]
            o_torso_up[i, k] = 1.0 - 2.0 * (q1 * q1 + q2 * q2)  # torso_up_from_quat
            for j in range(hip_q.shape[0]):
                o_hip[i, k, j] = hip_sign[j] * (qpos[r, t, hip_q[j]] - hip_neutral[j])  # hip_angles_from_qpos
                o_knee[i, k, j] = qpos[r, t, knee_q[j]]
                force = sensordata[r, t, foot_adr[j]]
                o_foot_force[i, k, j] = force
                o_contact[i, k, j] = force > 0
            o_power[i, k] = power[r, t]
            o_cpg_x[i, k, :] = cpg_x[i, t, :]
            o_ctrl[i, k, :] = ctrl[i, t, :]
            o_mode[i, k] = mode_index[i, t]
            o_qpos[i, k, :] = qpos[r, t, :]
        prev_time[i] = time[r, T - 1]
    return True


def power_stats(force, velocity, out=None):
    """:func:`cpg_mj.sim.backends.power_stats` compiled, for (n, nsteps, sub, nu) arrays
    with at most :data:`MAX_SUM` actuators and substeps; ``out``: its three arrays to write
    into, (n, nsteps), (n, nsteps, nu) and (n, nsteps, nu)."""
    n, T, S, nu = force.shape
    power, act_power, act_force_sq = out or (np.empty((n, T)), np.empty((n, T, nu)), np.empty((n, T, nu)))
    jit.compiled(_power_stats)(force, velocity, power, act_power, act_force_sq)
    return power, act_power, act_force_sq


def _power_stats(force, velocity, power, act_power, act_force_sq):  # pragma: no cover - compiled
    n, T, S, nu = force.shape
    # rows 0 .. S - 1: |force x velocity| of each substep; row S: their sums over actuators
    buf = np.empty((S + 1, max(nu, S)))
    for i in range(n):
        for t in range(T):
            for s in range(S):
                for a in range(nu):
                    buf[s, a] = abs(force[i, t, s, a] * velocity[i, t, s, a])
            for row in range(S + 1):  # pairwise_sum of each row, from +0.0
                m = nu if row < S else S
                if m < 8:
                    res = 0.0
                    for k in range(m):
                        res = res + buf[row, k]
                else:
                    r0, r1, r2, r3 = buf[row, 0], buf[row, 1], buf[row, 2], buf[row, 3]
                    r4, r5, r6, r7 = buf[row, 4], buf[row, 5], buf[row, 6], buf[row, 7]
                    k = 8
                    while k < m - m % 8:
                        r0, r1, r2, r3 = r0 + buf[row, k], r1 + buf[row, k + 1], r2 + buf[row, k + 2], r3 + buf[row, k + 3]
                        r4, r5, r6, r7 = r4 + buf[row, k + 4], r5 + buf[row, k + 5], r6 + buf[row, k + 6], r7 + buf[row, k + 7]
                        k += 8
                    res = 0.0 + (((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)))
                    while k < m:
                        res = res + buf[row, k]
                        k += 1
                if row < S:
                    buf[S, row] = res
                else:
                    power[i, t] = res / S
            for a in range(nu):
                p = 0.0
                q = 0.0
                for s in range(S):
                    f = force[i, t, s, a]
                    p = p + f * velocity[i, t, s, a]
                    q = q + f * f
                act_power[i, t, a] = p / S
                act_force_sq[i, t, a] = q / S


def warnings(warning, rows, warn, fail_substep) -> bool:
    """``warn[r] = warning[rows[r], :, 1]`` (MuJoCo's warning counters of simulation
    ``rows[r]``) and ``fail_substep[:] = -1``, as a chunk's numpy code does; returns
    whether any counter is above 0."""
    return jit.compiled(_warnings)(warning, rows, warn, fail_substep)


def _warnings(warning, rows, warn, fail_substep):  # pragma: no cover - compiled
    raised = False
    for r in range(rows.shape[0]):
        i = rows[r]
        fail_substep[r] = -1
        for w in range(warn.shape[1]):
            c = warning[i, w, 1]
            warn[r, w] = c
            raised = raised or c != 0
    return raised
