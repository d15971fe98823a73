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

import concurrent.futures
import functools
import math
from typing import Sequence

import mujoco
import mujoco.batch
import numpy as np

from cpg_mj.network.cpg import CPGNetwork, NetworkState
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.network.schedule import Schedule
from cpg_mj.robots.legs import LegMapping, MappingBatch, leg_targets
from cpg_mj.robots.spec import LEGS
from cpg_mj.sim import kernels
from cpg_mj.sim.backends import CHUNK_STEPS, BatchBackend, Recorder, SingleBackend, check_kicks, plan_runs, ramps
from cpg_mj.sim.config import (
    MAX_CPG_SUBSTEPS,
    MAX_FREQUENCY_HZ,
    MAX_NETWORK_STEPS,
    WARNING_NAMES,
    SimConfig,
)
from cpg_mj.sim.memory import check_recording_memory
from cpg_mj.sim.recording import Recording
from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import number

MAX_TURN = 0.5
"""The largest turn :meth:`Simulation.steer` takes: half the hip swing more on one side."""
TURN_SIDE = np.array([-1.0 if leg[0] == "L" else 1.0 for leg in LEGS])
"""Per leg (:data:`~cpg_mj.robots.spec.LEGS`), how a turn scales its hip swing."""


class Simulation:
    """A physics run of one network per simulation, advanced control step by control step.

    :func:`simulate` is ``Simulation(...).run()`` followed by :meth:`recordings`. The object
    form adds checkpoints: :meth:`checkpoint` captures MuJoCo's ``mjSTATE_INTEGRATION``
    state of every simulation, the network state and the recording so far, and
    :meth:`restore` on a new :class:`Simulation` of the same inputs resumes bit for bit.

    Args: see :func:`simulate`.
    """

    def __init__(self, config: SimConfig, schedules, seeds, batched: bool = True, nthread: int = 0,
                 frequencies=None, models=None, kicks=None, mappings=None, max_frequency_hz=None):
        schedules = [Schedule.constant(s) if isinstance(s, TransitionMatrix) else s for s in schedules]
        seeds = list(seeds)
        if len(schedules) != len(seeds) or not schedules:
            raise ParameterError(
                f"need one seed per schedule, got {len(schedules)} schedules and {len(seeds)} seeds"
            )
        self.config = config
        self.plan = plan = plan_runs(config, schedules, seeds)
        self.n, self.T = len(schedules), config.steps
        check_recording_memory(self.n, self.T, plan.model)  # before any buffer or step
        if models is not None:
            models = list(models)
            if len(models) != self.n or not all(isinstance(m, mujoco.MjModel) for m in models):
                raise ParameterError(f"models must be one MjModel per simulation ({self.n}), got {len(models)}")
            for m in models:
                if (m.nq, m.nv, m.nu, m.nsensordata) != (plan.model.nq, plan.model.nv, plan.model.nu,
                                                          plan.model.nsensordata):
                    raise ParameterError("every per-simulation model needs the layout of the robot's model")
        self.models = models
        self.nthread = nthread
        self.backend = BatchBackend(plan, nthread, models) if batched else SingleBackend(plan, models)
        self._kicks = check_kicks(kicks, self.n, self.T)
        jnt = plan.model.body_jntadr[plan.robot.layout.torso_id]
        a = int(plan.model.jnt_dofadr[jnt])
        self._free_lin = slice(a, a + 3)
        self.push_time = [[] for _ in range(self.n)]
        self.push_dv = [[] for _ in range(self.n)]
        self.net = CPGNetwork(plan.net_params, [s.entries[0][1] for s in schedules], x0=plan.x0, v0=plan.v0)
        self.rec = Recorder(plan, self.T)
        self.robot = plan.robot
        self.mapping = config.mapping if config.mapping is not None else plan.robot.mapping
        if mappings is not None:
            mappings = list(mappings)
            if len(mappings) != self.n:
                raise ParameterError(f"mappings must give one LegMapping per simulation ({self.n}), got {len(mappings)}")
            self.mapping = MappingBatch.of(mappings)
        self._switches = [dict(s.entries) for s in schedules]
        self._switch_steps = frozenset(k for s in schedules for k in s.switch_steps() if k > 0)
        self._entry_index = [{st: j for j, (st, _) in enumerate(s.entries)} for s in schedules]
        self.k = 0
        self.mode_index = np.zeros(self.n, dtype=np.int64)
        self.alive = np.ones(self.n, dtype=bool)
        self.turn = np.zeros(self.n)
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
        self._freq = self._frequency_plan(frequencies, max_frequency_hz)
        self._kernels = kernels.available()
        self._mapping_rows = None
        self._flag_buffers = {}
        self._works = {}
        dt = config.control_dt
        self._times = (np.arange(self.T) + 1) * dt  # each sample's time
        self._ramps = ramps(self.T, dt, config.ramp_s)
        self._kick_steps = sorted({k for ks in self._kicks for k, _ in ks})
        self._every, self._none = np.arange(self.n), np.zeros(0, dtype=np.int64)

    def _frequency_plan(self, frequencies, ceiling=None):
        """Per-simulation gait-frequency schedules: ``{control step: Hz}`` each, or None.

        Without one every simulation runs at ``config.frequency_hz`` exactly as before.
        With one, the RK4 steps per control step are fixed for the whole run by the
        fastest frequency of any schedule (so the network step never exceeds ``cpg.dt``)
        and each network's step is ``control_dt * f * 2 pi / B / substeps`` from the
        entry's control step on: the network's phase is continuous, only its rate changes.
        """
        if frequencies is None:
            if ceiling is not None:
                raise ParameterError("max_frequency_hz needs frequency schedules")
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
        if ceiling is not None:
            fmax = max(fmax, number(ceiling, "max_frequency_hz", gt=0, le=MAX_FREQUENCY_HZ))
        self.frequency_ceiling_hz = fmax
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
        by_step = {}
        for i, d in enumerate(out):
            for step, hz in d.items():
                by_step.setdefault(step, {})[i] = hz
        return by_step  # {control step: {simulation: Hz}}

    def steer(self, i: int, mode: TransitionMatrix | None = None, mode_index: int | None = None,
              frequency_hz: float | None = None, mapping: LegMapping | None = None,
              turn: float | None = None) -> None:
        """Change simulation ``i``'s mode, gait frequency, leg mapping or turn from the
        current control step on: the closed-loop control of a caller that runs the
        simulation a few steps at a time (:meth:`run` with ``until``) and reads the state in
        between.

        ``turn`` in [-:data:`MAX_TURN`, :data:`MAX_TURN`] scales the hip swing of the left
        legs by ``1 - turn`` and of the right legs by ``1 + turn`` (a positive turn yaws the
        robot to its left, as a differential stride does); 0 (the default) leaves the
        motion exactly as it was.

        A mode switches at once (or blends, with ``switch_blend_cycles``), ``mode_index`` is
        what the recording's ``mode_index`` holds from now on; a frequency needs frequency
        schedules (``frequencies``) and may not exceed the RK4 steps they fixed (raise
        ``max_frequency_hz`` for a controller that will speed up); a mapping needs one
        mapping per simulation (``mappings``).
        """
        if mode is not None:
            self._switch(i, mode, self.k)
        if mode_index is not None:
            self.mode_index[i] = int(mode_index)
        if frequency_hz is not None:
            if self._freq is None:
                raise ParameterError("steering the frequency needs frequency schedules (frequencies=...)")
            hz = number(frequency_hz, "frequency_hz", gt=0, le=self.frequency_ceiling_hz)
            self._freq.setdefault(self.k, {})[i] = hz
        if mapping is not None:
            if not isinstance(self.mapping, MappingBatch):
                raise ParameterError("steering the leg mapping needs one mapping per simulation (mappings=...)")
            self.mapping = self.mapping.with_row(i, mapping)
        if turn is not None:
            self.turn[i] = number(turn, "turn", ge=-MAX_TURN, le=MAX_TURN)

    def _switch(self, i: int, mode: TransitionMatrix, k: int) -> None:
        """Switch simulation ``i`` to ``mode`` at control step ``k``: at once, or a blend
        starting there (``switch_blend_cycles``; never at step 0)."""
        if self.blend_steps and k > 0:
            self.blend_from[i] = self.net.coeffs[i]
            self.blend_to[i] = mode.array
            self.blend_k0[i] = k
        else:
            self.net.set_modes(mode, ids=[i])

    def steer_frequencies(self, hz) -> None:
        """Every simulation's gait frequency from the current control step on, at once
        (:meth:`steer`'s ``frequency_hz`` for all of them): ``hz`` one value per simulation."""
        if self._freq is None:
            raise ParameterError("steering the frequency needs frequency schedules (frequencies=...)")
        a = np.array(hz, dtype=float)
        if a.shape != (self.n,) or not (a.min() > 0 and a.max() <= self.frequency_ceiling_hz):  # NaN fails both
            raise ParameterError(f"frequencies must be {self.n} numbers in (0, {self.frequency_ceiling_hz:g}] Hz")
        self._freq[self.k] = a  # every simulation's: whatever was steered at this step before

    def _set_frequency(self, k: int) -> None:
        d = self._freq.pop(k, None)  # {simulation: Hz}, or every simulation's Hz (steer_frequencies)
        if isinstance(d, np.ndarray):
            self.frequency[:] = d
            self.net.dt[:, 0] = self.config.control_dt * d * self.config.cpg.period / self.cpg_substeps
        elif d:
            ids = np.fromiter(d.keys(), dtype=np.int64, count=len(d))
            hz = np.fromiter(d.values(), dtype=float, count=len(d))
            self.frequency[ids] = hz
            self.net.dt[ids, 0] = self.config.control_dt * hz * self.config.cpg.period / self.cpg_substeps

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

    def _mapping_batch(self) -> MappingBatch:
        """The leg mapping as one row per simulation (:mod:`~cpg_mj.sim.kernels`' input)."""
        if isinstance(self.mapping, MappingBatch):
            return self.mapping
        if self._mapping_rows is None:
            self._mapping_rows = MappingBatch.of([self.mapping] * self.n)
        return self._mapping_rows

    def _flags(self, n: int, nsteps: int):
        """Two (n, nsteps) boolean buffers for a chunk's checks, kept for the next chunk."""
        key = (n, nsteps)
        return self._flag_buffers.get(key) or self._flag_buffers.setdefault(key, (np.empty(key, bool), np.empty(key, bool)))

    def _quiet_steps(self, k: int, end: int) -> int:
        """How many control steps from ``k`` (before ``end``) the network runs unchanged:
        ``k`` itself and the following ones with no switch, blend or frequency change."""
        if self.blend_steps and (self.blend_k0 >= 0).any():
            return 1
        freq = self._freq or ()
        for kk in range(k + 1, end):
            if kk in self._switch_steps or kk in freq:
                return kk - k
        return end - k

    def _work(self, nsteps: int, keep: bool = True) -> tuple:
        """Arrays for :meth:`_controls` to compute a chunk of ``nsteps`` steps into, ``(xs, vs,
        mode, bad_net, finite, ControlsWork or None)``; with ``keep`` made once per length,
        for chunks computed and advanced in turn (a closed loop's steps)."""
        w = self._works.get(nsteps) if keep else None
        if w is None:
            n, e = self.n, np.empty
            w = (e((nsteps, n, 4)), e((nsteps, n, 4)), e((n, nsteps), dtype=np.int64), e((n, nsteps), dtype=bool),
                 e((n, nsteps), dtype=bool), kernels.ControlsWork(nsteps, n, self.robot.layout.nu) if self._kernels else None)
            if keep:
                self._works = {**(self._works if len(self._works) < 8 else {}), nsteps: w}  # lengths vary before kicks
        return w

    def _controls(self, k0: int, nsteps: int, work: tuple | None = None):
        """Network and leg mapping for control steps ``k0 .. k0 + nsteps - 1`` (open loop).

        The network advances step by step; the leg mapping and the controls are computed
        for the whole chunk at once (they are elementwise in the step). Touches only the
        network's side of the simulation (network, switches, blends, frequencies,
        ``mode_index``), so it may run in another thread while the physics runs the
        previous chunk.

        Returns ``(ctrl, cpg_x, mode_index, bad_ctrl, bad_net)``: arrays over
        (simulation, step); ``bad_ctrl`` marks non-finite targets, ``bad_net`` a network
        that is not finite after the step. ``work``: :meth:`_work`'s arrays to compute into
        (then the next call overwrites them), or None for new ones.
        """
        n = self.n
        net = self.net
        amp, omega = 2 * self.plan.net_params.A, self.plan.net_params.B
        xs, vs, mode, bad_net, finite_all, cwork = work or self._work(nsteps, keep=False)
        j = 0
        while j < nsteps:
            k = k0 + j
            if k in self._switch_steps:
                for i in range(n):
                    if k in self._switches[i]:
                        self._switch(i, self._switches[i][k], k)
                        self.mode_index[i] = self._entry_index[i][k]
            if self.blend_steps:
                self._blend(k)
            if self._freq is not None:
                self._set_frequency(k)
            run = self._quiet_steps(k, k0 + nsteps)
            finite = finite_all if run == nsteps else np.empty((n, run), dtype=bool)
            net.sample(run, self.cpg_substeps, xs[j:j + run], vs[j:j + run], finite)
            mode[:, j:j + run] = self.mode_index[:, None]
            np.logical_not(finite, out=bad_net[:, j:j + run])
            j += run
        turn = (1.0 + self.turn[:, None] * TURN_SIDE) if self.turn.any() else None
        if self._kernels:
            c, bad = kernels.controls(self._mapping_batch(), xs, vs, amp, omega, self._ramps[k0:k0 + nsteps], turn,
                                      self.robot.layout, self.config.hip_radius_cap, cwork)
            return c, np.ascontiguousarray(xs.transpose(1, 0, 2)), mode, bad, bad_net  # one step: no copy
        hip, knee = leg_targets(self.mapping, xs, vs, amp, omega, self._ramps[k0:k0 + nsteps].reshape(-1, 1, 1),
                                self.config.hip_radius_cap)
        if turn is not None:
            hip = hip * turn
        c = self.robot.ctrl(hip, knee)
        # MuJoCo zeroes every control on a NaN and clamps an infinite one silently (and
        # so does the ctrlrange clip in robot.ctrl): refuse both, before clipping.
        bad = ~(np.isfinite(hip).all(axis=-1) & np.isfinite(knee).all(axis=-1) & np.isfinite(c).all(axis=-1))
        if bad.any():
            c[bad] = self.robot.neutral_ctrl()  # never handed to MuJoCo; the run has failed
        return (np.ascontiguousarray(c.transpose(1, 0, 2)), np.ascontiguousarray(xs.transpose(1, 0, 2)), mode,
                np.ascontiguousarray(bad.T), bad_net)

    def _advance(self, nsteps: int, controls, then=None):
        """``nsteps`` control steps of ``controls`` (:meth:`_controls`): one physics call,
        checks of every step, record. ``then``: called once the physics call has returned,
        before the checks (:meth:`run` starts the next chunk's controls there); returns its
        result."""
        k0, dt, sub = self.k, self.config.control_dt, self.plan.substeps
        ctrl, cpg_x, mode, bad_ctrl, bad_net = controls
        self.rec.a["t"][k0:k0 + nsteps] = self._times[k0:k0 + nsteps]
        if self.alive.all():
            dead_before, ids = self._none, self._every
        else:
            dead_before, ids = np.flatnonzero(~self.alive), np.flatnonzero(self.alive)
        every = ids.size == self.n
        c = self.backend.run(ids, ctrl if every else ctrl[ids]) if ids.size else None
        started = then() if then is not None else None
        if ids.size:
            if self._kernels:
                finite, stalled = self._flags(ids.size, nsteps)
                if kernels.check_and_store(self.rec, k0, ids, c, cpg_x, ctrl, mode, bad_ctrl, bad_net, self.prev_time,
                                           finite, stalled):  # the common case: every step good, recorded
                    self.rec.hold(dead_before, k0, k0 + nsteps)
                    self.k += nsteps
                    return started
            else:
                finite = (np.isfinite(c.qpos).all(axis=2) & np.isfinite(c.qvel).all(axis=2)
                          & np.isfinite(c.sensordata).all(axis=2) & np.isfinite(c.power))
                prev = np.concatenate([self.prev_time[ids, None], c.time[:, :-1]], axis=1)
                stalled = ~(c.time > prev)
                if (every and not (bad_ctrl.any() or bad_net.any() or (c.fail_substep >= 0).any() or stalled.any())
                        and finite.all()):  # the common case: every step good
                    self.rec.store(k0, ids, nsteps, c.qpos, c.sensordata, c.power, cpg_x, ctrl, mode, c.act_power,
                                   c.act_force_sq)
                    self.prev_time[:] = c.time[:, -1]
                    self.k += nsteps
                    return started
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
                    names = [WARNING_NAMES[w] for w in np.flatnonzero(c.warn[jj])]
                    why = f"MuJoCo warning {', '.join(names)} (state diverged and was reset)"
                elif b == j_phys[jj]:
                    why = "non-finite physics state" if not finite[jj, b] else "simulation time did not advance"
                self._fail(i, why, t_fail)
        self.rec.hold(dead_before, k0, k0 + nsteps)
        self.k += nsteps
        return started

    def run(self, until: int | None = None, progress=None) -> "Simulation":
        """Advance to control step ``until`` (default: the end of the run).

        The run goes in chunks of at most :data:`CHUNK_STEPS` control steps (shorter before
        a kick). Nothing outside the network can change the controls until ``run`` returns,
        so a second thread computes the next chunk's controls while this chunk is checked and
        recorded, not while MuJoCo steps it (its threads have every core then); the numbers
        are the same as computed in turn. With ``nthread=1`` (a worker that is one core of a
        cluster) everything runs in turn on the calling thread.
        """
        until = self.T if until is None else int(until)
        if not self.k <= until <= self.T:
            raise ParameterError(f"cannot run from step {self.k} to step {until} (run has {self.T})")
        kick_steps = self._kick_steps
        chunks, k = [], self.k
        while k < until:
            nxt = next((kk for kk in kick_steps if kk > k), None)
            stop = until if nxt is None else min(until, nxt)
            chunks.append((k, min(CHUNK_STEPS, stop - k)))
            k += chunks[-1][1]
        if len(chunks) < 2 or self.nthread == 1:  # one thread: this process has one core
            for k0, n in chunks:
                self._chunk(n, self._controls(k0, n, self._work(n)), kick_steps, progress)
            return self
        with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="cpg-mj-controls") as pool:
            controls = self._controls(*chunks[0])
            for j, (_, n) in enumerate(chunks):
                then = functools.partial(pool.submit, self._controls, *chunks[j + 1]) if j + 1 < len(chunks) else None
                controls = self._chunk(n, controls, kick_steps, progress, then)
        return self

    def _chunk(self, n: int, controls, kick_steps, progress, then=None):
        """One chunk (:meth:`_advance`), then its kicks and its progress report. Returns the
        result of the future ``then`` returned (the next chunk's controls), waited for before
        the report."""
        ahead = self._advance(n, controls, then)
        ahead = ahead.result() if ahead is not None else None
        if self.k in kick_steps:
            self._apply_kicks(self.k)
        if progress is not None:
            progress(self.k, self.T)
        return ahead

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


def simulate(config: SimConfig, schedules: Sequence[Schedule | TransitionMatrix], seeds: Sequence[int],
             batched: bool = True, nthread: int = 0, progress=None, frequencies=None, models=None, kicks=None,
             mappings=None) -> list[Recording]:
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
        mappings: optional :class:`~cpg_mj.robots.legs.LegMapping` per simulation (a
            tuned gait per candidate); ``None``: the config's (or the robot's) for all.

    Returns:
        One :class:`~cpg_mj.sim.recording.Recording` per simulation: the arrays of
        :data:`RECORD_FIELDS` (``t`` is (T,), the others (T, ...)), and ``mass`` (kg),
        ``failure`` ('' or the reason), ``failure_time`` (s or NaN), ``seed``,
        ``schedule`` (text), ``robot``, ``frequency_hz``, ``standing_height``,
        ``hip_height``, ``control_dt``.
    """
    return Simulation(config, schedules, seeds, batched, nthread, frequencies, models=models,
                      kicks=kicks, mappings=mappings).run(progress=progress).recordings()


def save_recording(path, rec) -> None:
    """Write a recording as the ``simulate`` npz format (atomically)."""
    io.save_recording(path, Recording.from_mapping(rec))
