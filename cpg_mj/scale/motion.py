"""A finished simulation's motion stepped again by MuJoCo alone, from its recorded controls.

``cpg-mj bench`` times this replay beside the pipeline (so pipeline / replay is the cost of
everything that is not physics), checks that it is the same motion bit for bit
(:func:`matches`), and counts MuJoCo's work per step on it and on the standing robot the
physics limit steps (:func:`per_step`): a walking robot's changing contacts take the
constraint solver more iterations a step than a robot standing still, so its physics costs
more than the limit's whatever the pipeline around it does.
"""

from __future__ import annotations

import numpy as np

RECORD = ("solver_niter", "ncon")
"""MjData fields :func:`per_step` records after every physics step: the iterations of each
constraint island, and the contacts."""


def controls(sim) -> np.ndarray:
    """The controls a finished simulation recorded, one per physics step."""
    return np.repeat(sim.rec.a["ctrl"], sim.plan.substeps, axis=1)


def batch(sim):
    """A batch of ``sim``'s model at its initial state, as the pipeline's own batch starts."""
    import mujoco
    import mujoco.batch

    plan = sim.plan
    b = mujoco.batch.Batch(plan.model, sim.n)
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
    b.bind("qpos")[:] = plan.qpos0
    b.bind("qvel")[:] = plan.qvel0
    b.bind("ctrl")[:] = plan.ctrl0
    b.forward()
    return b


def replay(sim, record=("qpos",) + RECORD) -> dict:
    """``sim``'s recorded controls stepped by MuJoCo alone from its initial state, in one
    rollout: the ``record`` items after every physics step, (n, steps, ...) each."""
    from cpg_mj.sim.backends import CTRL_SPEC

    ctrl = controls(sim)
    return batch(sim).rollout(ctrl.shape[1], ctrl, control_spec=CTRL_SPEC, record=record)


def matches(sim, replayed: dict | None = None) -> bool:
    """Whether MuJoCo alone, given the controls a finished simulation recorded (one
    rollout from its initial state), steps the same motion: the check that the pipeline's
    physics is nothing but MuJoCo's stepping of its controls. ``replayed``: its
    :func:`replay`, when already made."""
    plan = sim.plan
    q = (replayed or replay(sim, ("qpos",)))["qpos"]
    alive = sim.alive
    return bool(np.array_equal(q[alive, plan.substeps - 1::plan.substeps], sim.rec.a["qpos"][alive]))


def standing_batch(spec, model, nsim: int, nthread: int = 0):
    """The standing robot the physics limit steps: a batch of ``nsim`` simulations of
    ``model`` (robot ``spec``'s) at its home keyframe (or the model's initial state)."""
    import mujoco.batch

    b = mujoco.batch.Batch(model, nsim, nthread=nthread)
    b.reset(keyframe=model.key(spec.home_key).id if spec.home_key else -1)
    return b


def standing_controls(spec, model, nsim: int, nstep: int) -> np.ndarray:
    """Its controls: the robot's standing controls for ``nstep`` physics steps, (nsim, nstep, nu)."""
    return np.ascontiguousarray(np.broadcast_to(spec.neutral_ctrl(), (nsim, nstep, model.nu)))


def _means(rec: dict, rows) -> dict:
    return {"solver_iterations": float(rec["solver_niter"][rows].sum(axis=-1).mean()),
            "contacts": float(rec["ncon"][rows].mean())}


def per_step(sim, replayed: dict | None = None) -> dict:
    """Per physics step and simulation, on average over every step of ``sim`` (a finished
    :class:`~cpg_mj.sim.simulation.Simulation`): solver iterations (summed over constraint
    islands) and contacts of its own motion (its :func:`replay`, or ``replayed`` when already
    made, over the simulations that did not fail) and of the standing robot the limit steps
    (its keyframe and standing controls for as many steps; one simulation, since every one
    of the limit's steps the same). Returns ``{"motion": {...}, "standing": {...}}``, each
    ``{"solver_iterations", "contacts"}``."""
    from cpg_mj.sim.backends import CTRL_SPEC

    moving = replayed or replay(sim, RECORD)
    spec = sim.plan.robot
    model = spec.load_model()
    nstep = sim.T * sim.plan.substeps
    standing = standing_batch(spec, model, 1).rollout(nstep, standing_controls(spec, model, 1, nstep),
                                                      control_spec=CTRL_SPEC, record=RECORD)
    return {"motion": _means(moving, np.flatnonzero(sim.alive)), "standing": _means(standing, slice(None))}


def check(sim) -> dict:
    """:func:`matches` and :func:`per_step` of ``sim`` from one :func:`replay`:
    ``{"same_physics": ..., "physics_per_step": ...}``."""
    replayed = replay(sim)
    return {"same_physics": matches(sim, replayed), "physics_per_step": per_step(sim, replayed)}


def per_step_text(load: dict) -> str:
    """:func:`per_step`'s result in words, for a line of the benchmark's output."""
    m, s = load["motion"], load["standing"]
    return (f"MuJoCo per step: {m['solver_iterations']:.2f} solver iterations and {m['contacts']:.2f} contacts on "
            f"this motion, {s['solver_iterations']:.2f} and {s['contacts']:.2f} standing")
