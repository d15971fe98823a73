"""Stability check of a robot and leg mapping driven by ideal CPG signals.

Each leg i gets the signal of a CPG locked exactly at mode lags:

    x_i = a cos(2 pi f t - 2 pi lag_i),    v_i = dx_i/dt in network units = -a sin(...)

(``omega = 1``), for each of the 8 modes of the paper (``PAPER_MODES``), from the standing
keyframe with a linear ramp, control at ``1 / control_dt`` Hz with several physics
substeps per control step. A seed perturbs the initial joint angles (normal, 0.01 rad)
and the CPG phases (normal, 0.01 cycles). Every control step checks the MuJoCo warning
counters, finiteness, the torso's upright component and its height.

    python experiments/tune_robot.py                       # both robots, defaults
    python experiments/tune_robot.py --robot quadruped --duty-factor 0.65
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import mujoco
import numpy as np

from cpg_mj.legs import LegMapping, leg_targets
from cpg_mj.modes import PAPER_MODES
from cpg_mj.robots import ROBOTS, RobotSpec, get_robot

CONTROL_DT = 0.01  # control period (s): 100 Hz
FREQUENCY = 2.0  # gait frequency (Hz)
SECONDS = 20.0  # simulated time per run (s)
RAMP_TIME = 1.0  # linear ramp from standing (s)
SETTLE_TIME = 2.0  # speed and contact statistics start here (s)
JOINT_NOISE = 0.01  # std of the initial joint-angle perturbation (rad)
PHASE_NOISE = 0.01  # std of the CPG phase perturbation (cycles)
CONTACT_FORCE = 1.0  # a foot touches when its touch sensor reads above this (N)
REQUIRE_FORWARD = {"quadruped": True, "dmc-quadruped": False}  # goal includes moving +x
MIN_SPEED = 0.1  # walk and trot goal on robots that must move forward (m/s)
MIN_PHASE = 0.04  # contact or air runs shorter than this are not steps (s)


@dataclasses.dataclass
class Run:
    """Result of one rollout.

    Attributes:
        min_up: minimum over control steps of torso z-axis . world z.
        min_height: minimum torso height over standing height.
        speed: forward (world x) speed from SETTLE_TIME to the end (m/s).
        displacement: world-x displacement over the whole run (m).
        lateral: world-y displacement over the whole run (m).
        warnings: MuJoCo warning counts at the first step any was set (0 if none).
        finite: state stayed finite.
        duty: fraction of steady-state control steps each foot touched, shape (4,).
        touchdowns: touchdowns per gait cycle of each foot, shape (4,), counting only
            contact and air phases of at least MIN_PHASE (1.0 = one clean step per cycle).
        raw_touchdowns: every touchdown per cycle, including grazing contacts.
        failed_at: time of the first failed check (s), or None.
    """

    min_up: float
    min_height: float
    speed: float
    displacement: float
    lateral: float
    warnings: int
    finite: bool
    duty: np.ndarray
    touchdowns: np.ndarray
    raw_touchdowns: np.ndarray
    failed_at: float | None

    @property
    def upright(self) -> bool:
        """torso_up >= 0.7 and height >= half standing at every step, no warning, finite."""
        return (
            self.min_up >= 0.7
            and self.min_height >= 0.5
            and self.warnings == 0
            and self.finite
        )

    @property
    def ok(self) -> bool:
        """Upright and moved forward (world +x)."""
        return self.upright and self.displacement > 0


def debounce(contact: np.ndarray, samples: int) -> np.ndarray:
    """Contact flags (T, feet) with every contact or air run shorter than ``samples`` flipped.

    Short air gaps inside a stance (a foot grazing the floor as the body rocks) and short
    touches inside a swing are removed, shortest runs first, so that what is left is the
    step pattern.
    """
    out = np.array(contact, dtype=bool)
    for j in range(out.shape[1]):
        c = out[:, j]
        while True:
            edges = np.flatnonzero(np.diff(c.astype(np.int8))) + 1
            starts = np.concatenate([[0], edges])
            lengths = np.diff(np.concatenate([starts, [c.size]]))
            inner = np.arange(1, len(starts) - 1)  # runs touching the ends are kept
            if inner.size == 0:
                break
            i = inner[np.argmin(lengths[inner])]
            if lengths[i] >= samples:
                break
            c[starts[i]:starts[i] + lengths[i]] = ~c[starts[i]]
        out[:, j] = c
    return out


def ideal_signals(t: float, lags: np.ndarray, frequency: float, amplitude: float = 1.0):
    """Ideal CPG outputs and derivatives (network units, omega = 1) at time t (s)."""
    arg = 2.0 * np.pi * (frequency * t - lags)
    return amplitude * np.cos(arg), -amplitude * np.sin(arg)


def rollout(
    robot: RobotSpec,
    mapping: LegMapping,
    lags,
    seed: int = 0,
    frequency: float = FREQUENCY,
    seconds: float = SECONDS,
    control_dt: float = CONTROL_DT,
    ramp_time: float = RAMP_TIME,
    model: mujoco.MjModel | None = None,
) -> Run:
    """Drive ``robot`` with ideal CPG signals at the given lags (cycles) and measure it."""
    model = robot.load_model() if model is None else model
    lay = robot.bind(model)
    data = mujoco.MjData(model)
    robot.reset(model, data)
    rng = np.random.default_rng(seed)
    hinges = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    data.qpos[model.jnt_qposadr[hinges]] += rng.normal(0.0, JOINT_NOISE, hinges.size)
    mujoco.mj_forward(model, data)
    lags = np.asarray(lags, dtype=float) + rng.normal(0.0, PHASE_NOISE, 4)
    substeps = int(round(control_dt / model.opt.timestep))
    if substeps < 1 or abs(substeps * model.opt.timestep - control_dt) > 1e-9:
        raise ValueError(f"control_dt {control_dt} is not a multiple of {model.opt.timestep}")
    steps = int(round(seconds / control_dt))
    settle = int(round(SETTLE_TIME / control_dt))
    x0 = data.xpos[lay.torso_id].copy()
    x_settle = x0
    min_up, min_h, warned, finite, failed_at = np.inf, np.inf, 0, True, None
    contact = np.zeros((steps, 4), dtype=bool)
    for k in range(steps):
        t = k * control_dt
        x, v = ideal_signals(t, lags, frequency)
        ramp = min(1.0, t / ramp_time) if ramp_time > 0 else 1.0
        hip, knee = leg_targets(mapping, x, v, amplitude=1.0, omega=1.0, ramp=ramp)
        data.ctrl[:] = robot.ctrl(hip, knee)
        mujoco.mj_step(model, data, nstep=substeps)
        up = data.xmat[lay.torso_id, 8]
        h = data.xpos[lay.torso_id, 2] / robot.standing_height
        min_up, min_h = min(min_up, up), min(min_h, h)
        contact[k] = data.sensordata[lay.foot_adr] > CONTACT_FORCE
        w = sum(data.warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING))
        fin = bool(np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all())
        if failed_at is None and (w or not fin or up < 0.7 or h < 0.5):
            failed_at = t + control_dt
        if w or not fin:
            warned, finite = int(w), fin
            break
        if k == settle - 1:
            x_settle = data.xpos[lay.torso_id].copy()
    x1 = data.xpos[lay.torso_id]
    steady = contact[settle:k + 1]
    cycles = max((k + 1 - settle) * control_dt * frequency, 1e-9)
    raw = (np.diff(steady.astype(int), axis=0) == 1).sum(axis=0) / cycles
    clean = debounce(steady, int(round(MIN_PHASE / control_dt)))
    touchdowns = (np.diff(clean.astype(int), axis=0) == 1).sum(axis=0) / cycles
    span = (k + 1 - settle) * control_dt
    return Run(
        min_up=float(min_up),
        min_height=float(min_h),
        speed=float((x1[0] - x_settle[0]) / span) if k >= settle and span > 0 else float("nan"),
        displacement=float(x1[0] - x0[0]),
        lateral=float(x1[1] - x0[1]),
        warnings=warned,
        finite=finite,
        duty=steady.mean(axis=0) if steady.size else np.full(4, np.nan),
        touchdowns=touchdowns,
        raw_touchdowns=raw,
        failed_at=failed_at,
    )


def goals_met(robot: RobotSpec, results: dict) -> bool:
    """The tuning goals: every run upright; on ours also forward, walk and trot >= 0.1 m/s."""
    runs = [r for rs in results.values() for r in rs]
    if not all(r.upright for r in runs):
        return False
    if not REQUIRE_FORWARD.get(robot.name, False):
        return True
    fast = all(np.mean([r.speed for r in results[m]]) >= MIN_SPEED
               for m in ("walk", "trot") if m in results)
    return fast and all(r.displacement > 0 for r in runs)


def check(robot: RobotSpec, mapping: LegMapping, seeds=(0, 1, 2), modes=PAPER_MODES, **kw):
    """Rollouts of every mode and seed: ``{mode name: [Run per seed]}``."""
    model = robot.load_model()
    return {m.name: [rollout(robot, mapping, m.intended_lags, s, model=model, **kw)
                     for s in seeds] for m in modes}


def table(robot: RobotSpec, results: dict) -> str:
    """Markdown table: per mode the worst seed's margins and the mean forward speed."""
    lines = [
        f"{robot.name}:",
        "| mode | min torso_up | min height ratio | speed m/s | lateral m | foot duty | "
        "touchdowns/cycle | upright | forward |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, runs in results.items():
        duty = np.mean([r.duty for r in runs], axis=0)
        td = np.mean([r.touchdowns for r in runs], axis=0)
        lines.append(
            f"| {name} | {min(r.min_up for r in runs):.3f} "
            f"| {min(r.min_height for r in runs):.3f} "
            f"| {np.mean([r.speed for r in runs]):+.3f} "
            f"| {np.mean([r.lateral for r in runs]):+.2f} "
            f"| {' '.join(f'{d:.2f}' for d in duty)} "
            f"| {' '.join(f'{d:.1f}' for d in td)} "
            f"| {'yes' if all(r.upright for r in runs) else 'NO'} "
            f"| {'yes' if all(r.displacement > 0 for r in runs) else 'no'} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    defaults = LegMapping()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", choices=[*ROBOTS, "all"], default="all")
    p.add_argument("--mode", action="append", help="mode name (repeatable; default all 8)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--frequency", type=float, default=FREQUENCY, help="gait frequency (Hz)")
    p.add_argument("--seconds", type=float, default=SECONDS)
    for f in dataclasses.fields(LegMapping):
        p.add_argument("--" + f.name.replace("_", "-"), type=float,
                       default=getattr(defaults, f.name))
    a = p.parse_args(argv)
    mapping = LegMapping(**{f.name: getattr(a, f.name) for f in dataclasses.fields(LegMapping)})
    modes = [m for m in PAPER_MODES if not a.mode or m.name in a.mode]
    names = list(ROBOTS) if a.robot == "all" else [a.robot]
    print(f"{mapping}, frequency {a.frequency} Hz, {a.seconds} s, control {CONTROL_DT} s, "
          f"{a.seeds} seeds")
    all_ok = True
    for name in names:
        robot = get_robot(name)
        t = time.perf_counter()
        res = check(robot, mapping, seeds=range(a.seeds), modes=modes,
                    frequency=a.frequency, seconds=a.seconds)
        model = robot.load_model()
        print(f"\n(timestep {model.opt.timestep} s, "
              f"{int(round(CONTROL_DT / model.opt.timestep))} substeps, "
              f"{time.perf_counter() - t:.1f} s wall)")
        print(table(robot, res))
        for mode, runs in res.items():
            for s, r in enumerate(runs):
                if r.failed_at is not None or r.warnings:
                    print(f"  {mode} seed {s}: failed at t={r.failed_at} s, "
                          f"warnings {r.warnings}, finite {r.finite}")
        met = goals_met(robot, res)
        print(f"goals met: {'yes' if met else 'NO'}")
        all_ok &= met
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
