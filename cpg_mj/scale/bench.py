"""Benchmarks: how close the full pipeline gets to MuJoCo's own stepping, and where users wait.

``cpg-mj bench`` measures, on the same model and the same number of steps:

- the physics limit: :meth:`mujoco.batch.Batch.rollout` of the robot with precomputed
  controls (the standing posture), all threads;
- the full pipeline: :func:`cpg_mj.sim.simulation.simulate` as ``evaluate`` runs it (CPG network,
  leg mapping, physics, per-step checks, recording), batched;
- their ratio at 1, 8, 32 and 128 simulations. The two advance in turn by slices of
  :data:`SLICE_STEPS` control steps (the order reversed every slice), for several rounds,
  on the same simulations and steps; the median and spread of each and the median of the
  per-round ratios are reported. A ratio above :data:`FAULT_RATIO` (the pipeline does
  strictly more work than the limit) can only come from noise, a busy machine slowing the
  limit's turns: it is reported as a measurement fault, with its spread, never as a result;
- beside them, the pipeline's own motion replayed by MuJoCo alone, and MuJoCo's work per
  step on it and on the standing robot (:mod:`cpg_mj.scale.motion`);
- the closed loop (:func:`closed_loop`): a speed loop that reads the state every control
  step, against the same limit, at 32 and 128 simulations (the best of them at 32 or more
  is its headline, as for the pipeline);
- the CPG network alone, per network step, at batch 1 and 128;
- video: wall seconds per second of 640x480 video (simulation, rendering and encoding),
  and the cost per frame of rendering and of encoding, measured separately;
- a line per user-facing command (:data:`COMMANDS`; today ``evaluate``): its wall time as
  a user sees it (a fresh process) and the share of it that is physics;
- optionally (``--compare-jobs``) ``evaluate`` with one video job against the default
  (one per core), side by side.

Numbers are printed; nothing is asserted (tests do not time anything).
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from cpg_mj.scale import motion
from cpg_mj.scale.study_times import COMMANDS, STUDY_COMMANDS, command_line, compare_jobs, median, spread  # noqa: F401

FAULT_RATIO = 1.05
"""A pipeline / limit ratio above this is a measurement fault, not a result."""


def _machine() -> dict:
    import mujoco

    return {"cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "mujoco": mujoco.__version__, "numpy": np.__version__, "processor": platform.processor() or ""}


SLICE_STEPS = 100
"""Control steps of one timed slice. The limit, the pipeline and the replay advance in
turn by one slice each, the order swapped every slice, so that the three see the same
machine: a shared cloud machine's speed drifts by a tenth or more within a second."""


def _slices(control_steps: int) -> list[int]:
    return [min(SLICE_STEPS, control_steps - k) for k in range(0, control_steps, SLICE_STEPS)]


def _limit_runner(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """The physics limit: ``start()`` makes a standing batch (untimed) and returns
    ``advance(n)``, one ``Batch.rollout`` of ``n`` control steps of the standing controls."""
    from cpg_mj.robots.registry import get_robot
    from cpg_mj.sim.backends import CTRL_SPEC
    from cpg_mj.sim.config import SimConfig

    spec = get_robot(robot)
    model = spec.load_model()
    sub = round(SimConfig().control_dt / model.opt.timestep)
    ctrl = {n: motion.standing_controls(spec, model, nsim, n * sub) for n in set(_slices(control_steps))}

    def start():
        b = motion.standing_batch(spec, model, nsim, nthread)
        return lambda n: b.rollout(n * sub, ctrl[n], control_spec=CTRL_SPEC, record=("qpos",))

    return start


def _runs(robot: str, nsim: int, control_steps: int):
    """What every timed run shares: its SimConfig, the paper's modes in turn over ``nsim``
    simulations, and the physics steps of ``control_steps`` control steps."""
    from cpg_mj.network.modes import PAPER_MODES
    from cpg_mj.robots.registry import get_robot
    from cpg_mj.sim.config import SimConfig

    cfg = SimConfig(robot=robot, seconds=control_steps / SimConfig().control_hz)
    nstep = control_steps * round(cfg.control_dt / get_robot(robot).load_model().opt.timestep)
    return cfg, [PAPER_MODES[i % len(PAPER_MODES)] for i in range(nsim)], nstep


def _pipeline_runner(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """The open-loop pipeline as ``simulate`` runs it: ``start()`` makes the
    :class:`~cpg_mj.sim.simulation.Simulation` (timed) and returns ``advance(n)``, which
    lets its one ``run`` go ``n`` more control steps (:func:`_held_run`) and makes the
    recordings at the end. So the next chunk's network and mapping are computed while MuJoCo
    steps this one, as in any run, and not in turn as separate ``run`` calls would."""
    from cpg_mj.sim.simulation import Simulation

    cfg, modes, _ = _runs(robot, nsim, control_steps)

    def start():
        S = Simulation(cfg, modes, list(range(nsim)), nthread=nthread)
        return _held_run(S)

    return start


def _held_run(S):
    """``advance(n)`` for ``S.run()`` in its own thread, held where a chunk ends (``run``'s
    progress report) after ``n`` more control steps, until the next ``advance``; at the end
    of the run it makes the recordings. A slice end that is not a chunk's end, and any error
    of the run, is raised by ``advance``."""
    import threading

    go, held = threading.Semaphore(0), threading.Semaphore(0)
    state = {"goal": 0, "error": None}

    def hold(k, total):
        if k > state["goal"]:
            raise RuntimeError(f"a chunk ran past the slice end at control step {state['goal']} (to {k})")
        if k == state["goal"] and k < total:
            held.release()
            go.acquire()

    def body():
        go.acquire()
        try:
            S.run(progress=hold)
            S.recordings()
        except BaseException as e:  # handed to the caller
            state["error"] = e
        held.release()

    threading.Thread(target=body, name="cpg-mj-bench-run", daemon=True).start()

    def advance(n):
        if state["goal"] >= S.T or state["error"] is not None:
            raise RuntimeError("the run has ended")
        state["goal"] += n
        go.release()
        held.acquire()
        if state["error"] is not None:
            raise state["error"]
    return advance


CLOSED_LOOP_SPEED_MPS = 0.3
"""The speed the closed-loop benchmark's loop holds (m/s)."""
CLOSED_LOOP_GAINS = (0.5, 1.0)
"""Its proportional and integral gains (the drive's defaults' order of magnitude)."""


def _closed_loop(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """A closed-loop run and its stepper: every control step, every simulation's measured
    speed (the torso's forward displacement over the last gait cycle, from the recording)
    sets its gait frequency through a PI loop (the drive's speed-loop law, vectorised over
    the simulations) before the next step is computed. Returns ``(S, advance)``:
    ``advance(n)`` runs ``n`` more control steps so."""
    from cpg_mj.sim.simulation import Simulation

    cfg, modes, _ = _runs(robot, nsim, control_steps)
    f0, dt = cfg.frequency_hz, cfg.control_dt
    S = Simulation(cfg, modes, list(range(nsim)), nthread=nthread, frequencies=[[(0, f0)]] * nsim,
                   max_frequency_hz=2 * f0)
    (kp, ki), gain, lag = CLOSED_LOOP_GAINS, f0 / CLOSED_LOOP_SPEED_MPS, max(1, int(round(1.0 / (f0 * dt))))
    integral, e, hz = np.zeros(nsim), np.empty(nsim), np.empty(nsim)
    x = S.rec.a["torso_pos"][:, :, 0]

    def advance(n):
        for _ in range(n):
            k = S.k
            S.run(until=k + 1)
            if k >= lag:  # the law, into its own arrays
                np.subtract(x[:, k], x[:, k - lag], out=e)
                np.subtract(CLOSED_LOOP_SPEED_MPS, np.divide(e, lag * dt, out=e), out=e)
                integral[:] += (ki * gain * dt) * e
                np.add(np.add(f0, np.multiply(kp * gain, e, out=hz), out=hz), integral, out=hz)
                S.steer_frequencies(np.minimum(np.maximum(hz, 0.3 * f0, out=hz), 2 * f0, out=hz))
    return S, advance


def closed_loop_run(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """One whole closed-loop run (:func:`_closed_loop`); returns the finished Simulation."""
    S, advance = _closed_loop(robot, nsim, control_steps, nthread)
    advance(control_steps)
    return S


def _closed_loop_runner(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """The closed loop as a timed runner: ``start()`` makes it, ``advance(n)`` steps it."""
    return lambda: _closed_loop(robot, nsim, control_steps, nthread)[1]


def closed_loop(robot: str, nsim: int, control_steps: int, rounds: int = 5, nthread: int = 0) -> dict:
    """The closed-loop pipeline against the physics limit, in alternating slices (as
    :func:`limit_and_pipeline`), beside its motion replayed by MuJoCo alone in slices and
    in one call per control step; and whether replaying its controls gives its motion."""
    sim = closed_loop_run(robot, nsim, control_steps, nthread)
    out = limit_and_pipeline(robot, nsim, control_steps, rounds, nthread,
                             pipeline=_closed_loop_runner(robot, nsim, control_steps, nthread),
                             replay=_replay_runner(sim), step_replay=_replay_runner(sim, per_step=True))
    out.update(motion.check(sim))
    return out


def _replay_runner(sim, per_step: bool = False):
    """MuJoCo alone stepping the controls ``sim`` (a finished
    :class:`~cpg_mj.sim.simulation.Simulation`) recorded, from its initial state: the
    physics of the very motion the pipeline made. ``start()`` makes the batch (untimed) and
    returns ``advance(n)``: one rollout of the next ``n`` control steps' controls, or with
    ``per_step`` ``n`` rollouts of one control step each, recording what the pipeline records
    as it calls MuJoCo (:func:`~cpg_mj.sim.backends.rollout`): MuJoCo's own cost of a closed loop."""
    from cpg_mj.sim import backends

    ctrl, sub = motion.controls(sim), sim.plan.substeps
    cuts, k = [], 0
    for n in ([1] * sim.T if per_step else _slices(sim.T)):
        cuts.append(np.ascontiguousarray(ctrl[:, k * sub:(k + n) * sub]))
        k += n

    def start():
        b, it = motion.batch(sim), iter(cuts)
        if not per_step:
            return lambda n: b.rollout(n * sub, next(it), control_spec=backends.CTRL_SPEC, record=("qpos",))
        out = backends.record_buffers(sim.plan.model, sim.n, sub)
        records = backends.direct_records(b, out)

        def advance(n):
            for _ in range(n):
                backends.rollout(b, sub, next(it), out, None, records)
        return advance

    return start


def _open_loop_sim(robot: str, nsim: int, control_steps: int, nthread: int = 0):
    """The open-loop run the pipeline measurement times, kept (for its replay)."""
    from cpg_mj.sim.simulation import Simulation

    cfg, modes, _ = _runs(robot, nsim, control_steps)
    return Simulation(cfg, modes, list(range(nsim)), nthread=nthread).run()


def _timed_round(runners: dict, slices, r: int, clock) -> dict:
    """One round: each runner started (only the pipeline's start timed: it is part of a
    run), then advanced slice by slice in turn, the order reversed every slice. Returns
    the seconds each took."""
    T = dict.fromkeys(runners, 0.0)
    adv = {}
    for key, start in runners.items():
        t = clock()
        adv[key] = start()
        if key == "P":
            T[key] += clock() - t
    order = list(runners)
    for j, n in enumerate(slices):
        for key in (order if (r + j) % 2 == 0 else order[::-1]):
            t = clock()
            adv[key](n)
            T[key] += clock() - t
    return T


def limit_and_pipeline(robot: str, nsim: int, control_steps: int, rounds: int = 5, nthread: int = 0,
                       pipeline=None, replay=None, step_replay=None, clock=time.perf_counter) -> dict:
    """The physics limit and the pipeline, measured in alternating slices for ``rounds`` rounds.

    Every round runs the limit and the pipeline (and the replay, when given) over
    ``control_steps`` control steps of ``nsim`` simulations, advancing each by
    :data:`SLICE_STEPS` control steps in turn (the order reversed every slice), so that
    each round's ratio compares the two on the same machine state; the pipeline's time
    includes making its simulation. Returns the medians, the median of the per-round
    ratios, their spreads and every round; ``ratio`` is None and ``fault`` says why when
    the median ratio exceeds :data:`FAULT_RATIO`. ``pipeline``: another runner in the
    pipeline's place (the closed loop). ``replay``: a runner of MuJoCo alone stepping the
    pipeline's own controls (:func:`_replay_runner`): ``replay_steps_per_s`` and
    ``ratio_to_replay`` (pipeline over replay, the cost of everything but the physics of
    that motion) are added. ``step_replay``: the same in one MuJoCo call per control step
    (:func:`_replay_runner` with ``per_step``): ``step_replay_steps_per_s``,
    ``step_replay_over_limit`` (MuJoCo's own cost of that call pattern) and
    ``ratio_to_step_replay`` (what the pipeline adds to it) are added.
    """
    runners = {"L": _limit_runner(robot, nsim, control_steps, nthread)}
    if replay is not None:
        runners["Q"] = replay
    if step_replay is not None:
        runners["R"] = step_replay
    runners["P"] = pipeline or _pipeline_runner(robot, nsim, control_steps, nthread)
    steps = nsim * _runs(robot, nsim, control_steps)[2]
    slices = _slices(control_steps)
    speed = {key: [] for key in runners}  # steps/s of each runner, per round
    for r in range(rounds):
        T = _timed_round(runners, slices, r, clock)
        for key in runners:
            speed[key].append(steps / T[key])
    out = {"rounds": rounds, "slice_steps": SLICE_STEPS, "spread": {}, "per_round": {}}

    def put(name: str, values: list) -> None:  # the median, the spread and every round of one series
        out[name], out["spread"][name], out["per_round"][name] = median(values), spread(values), values

    L, P = speed["L"], speed["P"]
    put("limit_steps_per_s", L)
    put("pipeline_steps_per_s", P)
    put("ratio", [p / ll for p, ll in zip(P, L)])
    ratio = out["ratio"]
    if "Q" in speed:
        put("replay_steps_per_s", speed["Q"])
        put("ratio_to_replay", [p / q for p, q in zip(P, speed["Q"])])
    if "R" in speed:
        put("step_replay_steps_per_s", speed["R"])
        put("ratio_to_step_replay", [p / q for p, q in zip(P, speed["R"])])
        put("step_replay_over_limit", [q / ll for q, ll in zip(speed["R"], L)])
    if ratio > FAULT_RATIO:
        sp = out["spread"]["ratio"]
        out["ratio"] = None
        out["fault"] = (f"pipeline / limit measured at {ratio:.2f} (rounds {sp['min']:.2f} to {sp['max']:.2f}, "
                        f"{rounds} rounds), above {FAULT_RATIO}: a measurement fault (a busy machine), not a result")
    return out


def cpg_cost_us(batch: int, steps: int = 2000) -> float:
    """Microseconds per network step (per network) of the CPG alone."""
    from cpg_mj.network.cpg import CPGNetwork
    from cpg_mj.network.modes import PAPER_MODES
    from cpg_mj.network.params import CPGParams

    net = CPGNetwork(CPGParams(), [PAPER_MODES[i % 8] for i in range(batch)])
    net.step(10)
    t = time.perf_counter()
    net.step(steps)
    return (time.perf_counter() - t) / steps / batch * 1e6


def video_cost(robot: str, seconds: float) -> dict:
    """What a video costs (:func:`cpg_mj.scale.bench_video.video_cost`)."""
    from cpg_mj.scale import bench_video

    return bench_video.video_cost(robot, seconds)


def run(robot: str = "quadruped", sizes=(1, 8, 32, 128), control_steps: int = 1000,
        video_seconds: float = 10.0, say=print, rounds: int = 5, commands=("evaluate",),
        evaluate_seconds: float = 20.0, compare_pairs: int = 0, closed_loop_sims=(32, 128)) -> dict:
    """Measure everything; returns the numbers (also printed line by line through ``say``).
    ``closed_loop_sims``: the closed loop's sizes (one number or several; 0 or () for none)."""
    from cpg_mj.robots.registry import get_robot
    from cpg_mj.selection.config import robot_setting
    from cpg_mj.util.errors import ParameterError

    spec = get_robot(robot)  # resolved once (a spec passes through); the commands timed get its name or file
    arg = robot if isinstance(robot, str) else robot_setting(spec)
    if not isinstance(arg, str) and commands:
        raise ParameterError(f"robot {spec.name!r} has no registry name or description file to give a command")
    out = {"robot": arg if isinstance(arg, str) else spec.name, "control_steps": control_steps,
           "rounds": rounds, "slice_steps": SLICE_STEPS, "machine": _machine(),
           "load_before": list(os.getloadavg()), "sizes": {}}
    say(f"load average {out['load_before'][0]:.2f} (1 min) on {os.cpu_count()} cores; "
        f"limit and pipeline in alternating slices of {SLICE_STEPS} control steps, {rounds} rounds")
    _measure_sizes(out, spec, sizes, control_steps, rounds, say)
    _best_batch(out)
    closed = tuple(n for n in ((closed_loop_sims,) if isinstance(closed_loop_sims, int) else closed_loop_sims) if n)
    if closed:
        _measure_closed_loop(out, spec, closed, control_steps, rounds, say)
    faults = {k: v["fault"] for k, v in out["sizes"].items() if v.get("fault")}
    if faults:
        out["faults"] = faults
    out["cpg_us_per_network_step"] = {"1": cpg_cost_us(1), "128": cpg_cost_us(128)}
    say(f"CPG alone: {out['cpg_us_per_network_step']['1']:.1f} us per network step at batch 1, "
        f"{out['cpg_us_per_network_step']['128']:.2f} us at batch 128")
    _measure_video(out, spec, video_seconds, say)
    _measure_commands(out, arg, commands, evaluate_seconds, say)
    if compare_pairs:
        _measure_jobs(out, arg, evaluate_seconds, compare_pairs, say)
    out["load_after"] = list(os.getloadavg())
    if out["pipeline_over_limit"] is None:
        say(f"best batch >= 32: no valid measurement ({out['pipeline_over_limit_fault']}); "
            f"load average {out['load_after'][0]:.2f}")
    else:
        sp = out["pipeline_over_limit_spread"]
        say(f"best batch >= 32: {out['best_batch']} sims, pipeline / limit = {out['pipeline_over_limit']:.2f} "
            f"({sp['min']:.2f}-{sp['max']:.2f} over {rounds} rounds; target >= 0.9); video target <= 0.5 s per s; "
            f"load average {out['load_after'][0]:.2f}")
    if out.get("closed_loop_best_batch"):
        each = ", ".join(f"{k} sims " + ("fault" if v["ratio"] is None else f"{v['ratio']:.2f}")
                         for k, v in out["closed_loop_sizes"].items())
        say(f"closed loop, best batch >= 32: {out['closed_loop_best_batch']} sims, closed loop / limit = "
            f"{out['closed_loop_over_limit']:.2f} (target >= 0.8); at each size: {each}")
    return out


def _measure_sizes(out: dict, robot, sizes, control_steps: int, rounds: int, say) -> None:
    """The physics limit and the pipeline at each batch size, into ``out["sizes"]``."""
    for n in sizes:
        sim = _open_loop_sim(robot, n, control_steps)
        m = limit_and_pipeline(robot, n, control_steps, rounds, replay=_replay_runner(sim))
        m.update(motion.check(sim))
        out["sizes"][str(n)] = m
        sp = m["spread"]
        line = (f"{n:4d} sims: physics limit {m['limit_steps_per_s']:9.0f} steps/s "
                f"({sp['limit_steps_per_s']['min']:.0f}-{sp['limit_steps_per_s']['max']:.0f}), pipeline "
                f"{m['pipeline_steps_per_s']:9.0f} ({sp['pipeline_steps_per_s']['min']:.0f}-"
                f"{sp['pipeline_steps_per_s']['max']:.0f}), ")
        if m["ratio"] is None:
            line += f"MEASUREMENT FAULT: {m['fault']}"
        else:
            line += f"ratio {m['ratio']:.2f} ({sp['ratio']['min']:.2f}-{sp['ratio']['max']:.2f})"
        say(line + _replay_text(m) + "; " + motion.per_step_text(m["physics_per_step"]))


def _replay_text(m: dict) -> str:
    if "replay_steps_per_s" not in m:
        return ""
    sp = m["spread"]["ratio_to_replay"]
    return (f"; the same motion replayed by MuJoCo alone {m['replay_steps_per_s']:.0f} steps/s "
            f"({'the same motion' if m.get('same_physics') else 'NOT THE SAME MOTION'}), pipeline / replay "
            f"{m['ratio_to_replay']:.2f} ({sp['min']:.2f}-{sp['max']:.2f})")


def _measure_closed_loop(out: dict, robot, sizes, control_steps: int, rounds: int, say) -> None:
    """The closed loop at each of ``sizes`` simulations (``out["closed_loop_sizes"]``); its best
    valid ratio at >= 32 simulations (else any), as the open loop's, the ``closed_loop*`` keys."""
    out["closed_loop_sizes"] = {}
    for nsim in sizes:
        m = out["closed_loop_sizes"][str(nsim)] = {**closed_loop(robot, nsim, control_steps, rounds), "sims": nsim}
        sp = m["spread"]
        line = (f"closed loop ({nsim} sims, the speed loop reads the state every control step): limit "
                f"{m['limit_steps_per_s']:.0f} steps/s, pipeline {m['pipeline_steps_per_s']:.0f} "
                f"({sp['pipeline_steps_per_s']['min']:.0f}-{sp['pipeline_steps_per_s']['max']:.0f}), ")
        line += (f"MEASUREMENT FAULT: {m['fault']}" if m["ratio"] is None else
                 f"ratio {m['ratio']:.2f} ({sp['ratio']['min']:.2f}-{sp['ratio']['max']:.2f}; target >= 0.8)")
        say(line + _replay_text(m) + _step_replay_text(m))
    best, eligible = _best_size(out["closed_loop_sizes"])
    m = out["closed_loop"] = eligible[max(eligible) if best is None else best]
    out.update(closed_loop_best_batch=best, closed_loop_over_limit=m["ratio"],
               closed_loop_over_replay=m.get("ratio_to_replay"),
               closed_loop_step_replay_over_limit=m.get("step_replay_over_limit"))


def _step_replay_text(m: dict) -> str:
    if "step_replay_steps_per_s" not in m:
        return ""
    sp = m["spread"]
    return (f"; replayed in one MuJoCo call per control step {m['step_replay_steps_per_s']:.0f} steps/s: "
            f"that call pattern alone / limit {m['step_replay_over_limit']:.2f} "
            f"({sp['step_replay_over_limit']['min']:.2f}-{sp['step_replay_over_limit']['max']:.2f}), pipeline / it "
            f"{m['ratio_to_step_replay']:.2f} ({sp['ratio_to_step_replay']['min']:.2f}-"
            f"{sp['ratio_to_step_replay']['max']:.2f})")


def _best_batch(out: dict) -> None:
    """The best pipeline / limit ratio among batches >= 32 (else among all), into ``out``."""
    best_n, eligible = _best_size(out["sizes"])
    if best_n is not None:
        m = eligible[best_n]
        out.update(best_batch=best_n, pipeline_over_limit=m["ratio"], pipeline_over_replay=m.get("ratio_to_replay"),
                   pipeline_over_limit_spread=m["spread"]["ratio"], limit_steps_per_s=m["limit_steps_per_s"],
                   pipeline_steps_per_s=m["pipeline_steps_per_s"])
    else:
        out["best_batch"] = out["pipeline_over_limit"] = None
        out["limit_steps_per_s"] = out["pipeline_steps_per_s"] = None
        out["pipeline_over_limit_fault"] = "; ".join(f"{k} sims: {v['fault']}" for k, v in eligible.items())


def _best_size(runs: dict):
    """``(best, eligible)`` of measurements by size: the sizes >= 32 (else all) by number, and
    the one with the best valid ratio (None if none is valid)."""
    eligible = {int(k): v for k, v in runs.items() if int(k) >= 32} or {int(k): v for k, v in runs.items()}
    valid = [k for k, v in eligible.items() if v["ratio"] is not None]
    return (max(valid, key=lambda k: eligible[k]["ratio"]) if valid else None), eligible


def _measure_video(out: dict, robot, video_seconds: float, say) -> None:
    """The cost of a video (a failure is reported in ``out``, not raised)."""
    try:
        v = video_cost(robot, video_seconds)
        out["video_wall_s_per_s"] = v["wall_s_per_s"]
        out["video_per_frame"] = v
        say(f"video: {v['wall_s_per_s']:.3f} wall s per s of 640x480 video (simulation + rendering + encoding); "
            f"per frame: render {v['render_ms_per_frame']:.1f} ms, encode {v['encode_ms_per_frame']:.1f} ms")
    except Exception as e:  # noqa: BLE001 - reported, not fatal
        out["video_wall_s_per_s"] = None
        out["video_error"] = " ".join(str(e).split())
        say(f"video: not measured ({out['video_error']})")


def _measure_commands(out: dict, robot, commands, evaluate_seconds: float, say) -> None:
    """Wall time of each command as a user waits for it (failures reported, not raised)."""
    out["commands"] = {}
    for name in commands:
        try:
            with tempfile.TemporaryDirectory() as d:
                r = COMMANDS[name](robot, evaluate_seconds, Path(d) / "run")
            r.pop("files", None)
            out["commands"][name] = r
            say(command_line(name, r))
        except Exception as e:  # noqa: BLE001 - reported, not fatal
            out["commands"][name] = {"error": " ".join(str(e).split())}
            say(f"{name}: not measured ({out['commands'][name]['error']})")


def _measure_jobs(out: dict, robot, evaluate_seconds: float, compare_pairs: int, say) -> None:
    """``evaluate --jobs 1`` against the default jobs, side by side (failures reported)."""
    say(f"evaluate ({evaluate_seconds:g} s, 3 seeds, videos): --jobs 1 against the default, side by side")
    try:
        c = compare_jobs(robot, evaluate_seconds, compare_pairs, say)
        out["compare_jobs"] = c
        busy = c["video_cores_busy"]
        busy_s = "?" if busy is None else f"{100 * busy['median']:.0f}%"
        say(f"default / --jobs 1 wall time: {c['ratio']:.2f} (pairs {c['ratio_spread']['min']:.2f}-"
            f"{c['ratio_spread']['max']:.2f}; target <= 0.8); cores busy making videos "
            f"{busy_s} (target >= 85%); "
            f"same videos: {'yes' if c['same_videos'] else 'NO'}")
    except Exception as e:  # noqa: BLE001 - reported, not fatal
        out["compare_jobs"] = {"error": " ".join(str(e).split())}
        say(f"compare jobs: not measured ({out['compare_jobs']['error']})")


def suite_wall_time(robot: str = "quadruped", seeds: int = 3, say=print, scheduler: str | None = None) -> dict:
    """Wall time of the full evaluation suite on one robot, without video: the flat run
    (8 modes x seeds, 20 s), every scenario of :mod:`cpg_mj.studies.scenarios` and the CoT-speed
    sweep, as ``cpg-mj evaluate --scenario all --no-video`` runs them (nothing written).

    With ``scheduler`` (a Dask scheduler's address) the suite runs as one task on that
    cluster's workers (which need cpg_mj installed) and its results travel back."""
    from cpg_mj.selection.config import SCENARIOS, EvalConfig
    from cpg_mj.studies.evaluate import run_evaluation

    cfg = EvalConfig(seeds=seeds).replace(robot=robot).replace(scenarios=list(SCENARIOS))
    t = time.perf_counter()
    if scheduler:
        from cpg_mj.scale.sweep import SweepError, connect

        client, _, _ = connect(scheduler, None, 1, say)
        try:
            res = client.submit(run_evaluation, cfg, progress=False, pure=False).result()
        except Exception as e:  # noqa: BLE001 - a worker's failure is one line, not its traceback
            from cpg_mj.util import io

            raise SweepError(f"the suite failed on the cluster at {scheduler}: "
                             f"{io.shorten(f'{type(e).__name__}: {e}', 300)}") from None
        finally:
            client.close()
    else:
        res = run_evaluation(cfg, progress=False)
    total = time.perf_counter() - t
    parts = {name: d["wall_s"] for name, d in res.scenarios["scenarios"].items()}
    runs = sum(d["runs"] for d in res.scenarios["scenarios"].values())
    out = {"suite_wall_s": total, "suite_runs": runs, "suite_parts_s": parts, "cpus": os.cpu_count(),
           "suite_where": f"Dask scheduler {scheduler}" if scheduler else "this process"}
    say(f"full suite ({getattr(robot, 'name', robot)}, {seeds} seeds, no video): {total:.1f} s wall for {runs} scenario runs + the speed "
        f"sweep on {os.cpu_count()} cores ({', '.join(f'{k} {v:.1f} s' for k, v in parts.items())}); target < 600 s")
    return out
