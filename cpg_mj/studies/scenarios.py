"""Scenarios: what each mode survives, not only how it walks on flat ground.

Tokiwa & Yamakawa leave the criteria of their section 5 open ("based on some evaluation
criteria, e.g. energy consumption"); locomotion work measures stability as what a robot
survives. Every scenario has one pass rule (:func:`run_passes`): a run passes when the
robot stays upright for the whole run **and** moves forward at least
:data:`PASS_SPEED_FRACTION` of the mode's own flat-ground speed (a mode that does not move
forward on flat ground passes nothing). Each threshold is searched **until it fails**
(:mod:`cpg_mj.studies.search`: grow, then bisect to the axis's resolution, up to a
physical sanity limit far beyond any robot here), one search per mode, each round one
:class:`mujoco.batch.Batch`; a mode's threshold never depends on which other modes are in
the study. A threshold is its bracket ``[value, next)``: the hardest level that held and
the easiest that failed.

``flat``
    Today's evaluation (:func:`cpg_mj.selection.evaluation.evaluate_modes`).
``push``
    A step of the whole robot's base velocity in each of four directions (``+x``, ``-x``,
    ``+y``, ``-y``) at :data:`cpg_mj.studies.pushes.PHASES` gait phases, the same kicks
    for every mode; the gait must resume after it. Per direction ``dv50_mps`` (half the
    phases fail) with its 95% interval, the worst phase and the momentum
    (:mod:`cpg_mj.studies.pushes`). Search: 0.5 m/s up to 10 m/s, to 0.1 m/s.
``friction``
    Every geom's sliding friction set to the level (MuJoCo takes the larger coefficient of
    a pair, so the floor contact uses it): the lowest coefficient that passes, searched
    from 0.5 down to 0.001, to 0.05.
``slope``
    Gravity tilted by the slope angle about the lateral (y) axis, so the floor plane *is*
    the slope and ``forward`` and ``height`` are measured in the slope frame: the steepest
    climb and the steepest descent that pass, from 5 deg up to 45 deg, to 1 deg.
``rough``
    A seeded random heightfield (:func:`heightfield`: uniform heights on a 5 cm grid over
    10 m x 4 m, a flat 0.8 m x 0.6 m patch under the start) of amplitude ``a``: heights
    uniform in ``[-a, a]`` about the floor's height, compiled in place, with the plane
    floor compiled 1 m down (:func:`rough_base_model`); a fresh terrain per seed. From 1 cm
    up to half the robot's hip height, to 2.5 mm.
``payload``
    Mass added to the torso as a fraction of the robot's mass (inertia scaled with it),
    from a quarter up to 5 times the robot's mass, to 5%.

The run folder keeps, per scenario, mode and threshold, the recording of the hardest level
that held and of the easiest that failed (``recordings/scenarios/``; pushes carry
``push_time_s`` and ``push_dv_mps``).
"""

from __future__ import annotations

import copy
import dataclasses
import html
import math
import time

import mujoco
import numpy as np

from cpg_mj.metrics.measures import compute_metrics
from cpg_mj.output.plots import plt, save_figure
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.selection.config import EvalConfig, parse_scenarios
from cpg_mj.sim.backends import apply_physics_overrides, check_run
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies import pushes
from cpg_mj.studies.pushes import PUSH_AXIS, PushThreshold
from cpg_mj.studies.search import Axis, Threshold, search
from cpg_mj.util.errors import ParameterError

SETTLE_S = 2.0
"""The metrics' window starts here in the scenario runs, s."""

SCENARIO_SECONDS = 8.0
"""Length of the friction, slope, rough and payload runs, s (6 s after settling)."""

PASS_SPEED_FRACTION = 0.5
"""A scenario run passes when it stays upright and moves forward at least this fraction of
the mode's own flat-ground speed (a push run: over its last 2 s, the gait resumed)."""

FRICTION_AXIS = Axis("lowest friction", "friction coefficient", start=0.5, limit=0.999, resolution=0.05,
                     to_level=lambda x: round(1.0 - x, 12))
"""Difficulty ``1 - mu``: from mu 0.5 down to 0.001, to 0.05. (Not to 0 itself: with no
friction at all MuJoCo's solver diverges within a fraction of a second, a numerical
failure that would be counted as the robot's.)"""

SLOPE_AXIS = Axis("steepest climb", "deg", start=5.0, limit=45.0, resolution=1.0)
"""Slope angle from 5 deg up to 45 deg, to 1 deg (uphill; downhill the same, negated)."""

PAYLOAD_AXIS = Axis("largest payload", "fraction of robot mass", start=0.25, limit=5.0, resolution=0.05)
"""Mass added to the torso from a quarter of the robot's mass up to 5 times it, to 5%."""

ROUGH_RESOLUTION_M = 0.0025
"""Rough-ground amplitude resolution, m."""


def rough_axis(robot: RobotSpec) -> Axis:
    """Roughness amplitude ``a`` (heights in ``[-a, a]``) from 1 cm up to half the robot's
    hip height, to :data:`ROUGH_RESOLUTION_M`."""
    return Axis("largest roughness", "m amplitude (heights in [-a, a])", start=0.01,
                limit=max(0.5 * float(robot.hip_height), 0.02), resolution=ROUGH_RESOLUTION_M)


HFIELD_CELL_M = 0.05
HFIELD_HALF_M = (5.0, 2.0)
HFIELD_FLAT_HALF_M = (0.4, 0.3)

G = 9.81


# ------------------------------------------------------------------------------ models
def heightfield(seed: int, nrow: int, ncol: int) -> np.ndarray:
    """The rough ground of a seed: heights in [0, 1], (nrow, ncol), flat (0.5) under the start."""
    rng = np.random.default_rng([int(seed), 0x5EED])
    h = rng.uniform(0.0, 1.0, (nrow, ncol))
    ys = (np.arange(nrow) + 0.5) / nrow * 2 * HFIELD_HALF_M[1] - HFIELD_HALF_M[1]
    xs = (np.arange(ncol) + 0.5) / ncol * 2 * HFIELD_HALF_M[0] - HFIELD_HALF_M[0]
    flat = (np.abs(ys)[:, None] <= HFIELD_FLAT_HALF_M[1]) & (np.abs(xs)[None, :] <= HFIELD_FLAT_HALF_M[0])
    h[flat] = 0.5
    return h


def _hfield_shape() -> tuple[int, int]:
    return (int(round(2 * HFIELD_HALF_M[1] / HFIELD_CELL_M)) + 1, int(round(2 * HFIELD_HALF_M[0] / HFIELD_CELL_M)) + 1)


def rough_base_model(robot: RobotSpec, amplitude: float) -> mujoco.MjModel:
    """The robot's model on rough ground of ``amplitude`` a (m): a heightfield geom
    ``cpg_rough`` whose heights span ``[-a, a]`` about the floor's height (flat data, 0.5,
    until a seed's heights are written by :func:`level_model`), and every plane floor of
    the model 1 m down, under the field, so that it floors no pit.

    The field's position and the floor's are compiled in: MuJoCo ignores a later edit of a
    static world geom's ``geom_pos`` in a compiled model (its ``geom_xpos`` keeps the
    compiled place), so they cannot be moved afterwards.
    """
    amp = max(float(amplitude), 1e-4)
    spec = robot.model_spec()  # the derived model, rebuilt from what the spec carries
    nrow, ncol = _hfield_shape()
    for g in spec.worldbody.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_PLANE:
            g.pos = [g.pos[0], g.pos[1], -1.0]
    spec.add_hfield(name="cpg_rough", size=[HFIELD_HALF_M[0], HFIELD_HALF_M[1], 2 * amp, 0.1], nrow=nrow, ncol=ncol,
                    userdata=[0.5] * (nrow * ncol))
    spec.worldbody.add_geom(name="cpg_rough", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="cpg_rough",
                            pos=[0.0, 0.0, -amp], rgba=[0.45, 0.4, 0.35, 1])
    model = spec.compile()
    robot.bind(model)
    return model


def level_model(base: mujoco.MjModel, robot: RobotSpec, kind: str, level: float, seed: int = 0) -> mujoco.MjModel:
    """A copy of ``base`` with one scenario level applied (see the module docstring)."""
    m = copy.copy(base)
    if kind == "friction":
        m.geom_friction[:, 0] = level
    elif kind == "slope":  # level: degrees, + uphill (gravity pulls towards -x)
        a = math.radians(level)
        m.opt.gravity[:] = (-G * math.sin(a), 0.0, -G * math.cos(a))
    elif kind == "payload":  # level: fraction of the robot's mass
        torso = robot.layout.torso_id
        m0 = m.body_mass[torso]
        add = level * float(np.sum(base.body_mass))
        m.body_mass[torso] = m0 + add
        m.body_inertia[torso] *= (m0 + add) / m0
    elif kind == "rough":  # level: amplitude a, m; the field's place is compiled in (rough_base_model)
        hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_HFIELD, "cpg_rough")
        if hid < 0 or abs(float(m.hfield_size[hid, 2]) - 2 * max(float(level), 1e-4)) > 1e-12:
            raise ParameterError(f"rough level {level:g} m needs the model of rough_base_model(robot, {level:g})")
        nrow, ncol = int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
        adr = int(m.hfield_adr[hid])
        m.hfield_data[adr:adr + nrow * ncol] = heightfield(seed, nrow, ncol).ravel()
    else:
        raise ParameterError(f"unknown scenario kind {kind!r}")
    return m


# ------------------------------------------------------------------------------ results
@dataclasses.dataclass
class ScenarioResult:
    """One scenario over every mode: thresholds per mode and key (a direction, or the
    threshold's name), the runs it took, and per mode and key the recordings of the last
    level that held and the first that failed (``{(mode, key, "held" | "failed"): rec}``)."""

    name: str
    thresholds: dict[str, dict[str, Threshold | PushThreshold]]  # mode -> key -> threshold
    runs: int
    wall_s: float
    recordings: dict = dataclasses.field(default_factory=dict)

    def table(self) -> dict:
        return {mode: {k: t.to_dict() for k, t in d.items()} for mode, d in self.thresholds.items()}


def _scenario_sim(cfg: EvalConfig, seconds: float, kind: str = "") -> SimConfig:
    """The run of a scenario: the evaluation's settings, except the one the scenario sets
    (friction for ``friction``, added mass for ``payload``)."""
    changes = {"seconds": seconds}
    if kind == "friction":
        changes["friction"] = None
    if kind == "payload":
        changes["added_mass_kg"] = 0.0
    return dataclasses.replace(cfg.sim, **changes)


def required_speed(flat_speed: float, fraction: float = PASS_SPEED_FRACTION) -> float:
    """The forward speed a scenario run needs to pass: ``fraction`` of the mode's own
    flat-ground speed (inf for a mode that does not move forward on flat ground)."""
    return fraction * flat_speed if flat_speed > 0 else math.inf


def run_passes(rec, mode, settle: float, need: float) -> bool:
    """The one pass rule: upright for the whole run and forward speed over the window
    (after ``settle``, along the run's start heading) at least ``need`` m/s."""
    met = compute_metrics(rec, intended_lags=mode.intended_lags, standing_height=rec.standing_height,
                          hip_height=rec.hip_height, settle=settle)
    return bool(met.upright) and met.forward_speed_mps >= need


class _Keeper:
    """Per (mode, key) the recording of the hardest level that held and of the easiest that
    failed, as the search goes (one run each: the first seed or phase)."""

    def __init__(self, harder_is_larger: bool = True):
        self.best: dict = {}
        self.sign = 1.0 if harder_is_larger else -1.0

    def offer(self, mode: str, key: str, level: float, passed: bool, rec) -> None:
        slot = (mode, key, "held" if passed else "failed")
        old = self.best.get(slot)
        x = self.sign * level
        if old is None or (passed and x > old[0]) or (not passed and x < old[0]):
            self.best[slot] = (x, rec)

    def recordings(self) -> dict:
        return {k: v[1] for k, v in self.best.items()}


def _level_search(cfg: EvalConfig, kind: str, key: str, axis: Axis, need: dict[str, float], nthread: int,
                  keeper: _Keeper) -> tuple[dict[str, Threshold], int]:
    """One axis of a graded scenario: per mode, its own search; each round one batch of the
    unfinished modes x seeds at their own levels."""
    robot = cfg.sim.robot
    sim = _scenario_sim(cfg, SCENARIO_SECONDS, kind)
    base = None if kind == "rough" else check_run(sim)[1]
    modes, seeds = list(cfg.modes), cfg.seed_list
    runs = 0

    def run_round(asks):
        nonlocal runs
        models, scheds, sds = [], [], []
        for i, lv in asks:
            b = base
            if kind == "rough":
                b = rough_base_model(robot, lv)
                apply_physics_overrides(b, robot, sim)
            for s in seeds:
                models.append(level_model(b, robot, kind, lv, seed=s))
                scheds.append(modes[i])
                sds.append(s)
        recs = simulate(sim, scheds, sds, nthread=nthread, models=models)
        runs += len(recs)
        fracs = []
        for j, (i, lv) in enumerate(asks):
            ok = [run_passes(recs[j * len(seeds) + k], modes[i], SETTLE_S, need[modes[i].name])
                  for k in range(len(seeds))]
            keeper.offer(modes[i].name, key, lv, all(ok), recs[j * len(seeds)])
            fracs.append(float(np.mean(ok)))
        return fracs

    ths = search(axis, len(modes), run_round)
    return {m.name: t for m, t in zip(modes, ths)}, runs


def _graded(cfg: EvalConfig, name: str, axes: dict[str, tuple[str, Axis]], need, nthread: int,
            harder_is_larger: bool = True) -> ScenarioResult:
    t0 = time.time()
    keeper = _Keeper(harder_is_larger)
    out: dict[str, dict[str, Threshold]] = {m.name: {} for m in cfg.modes}
    runs = 0
    for key, (kind, axis) in axes.items():
        th, n = _level_search(cfg, kind, key, axis, need, nthread, keeper)
        runs += n
        for m, t in th.items():
            out[m][key] = t
    return ScenarioResult(name, out, runs, time.time() - t0, keeper.recordings())


def run_friction(cfg: EvalConfig, need: dict[str, float], nthread: int = 0) -> ScenarioResult:
    return _graded(cfg, "friction", {"lowest": ("friction", FRICTION_AXIS)}, need, nthread, harder_is_larger=False)


def run_payload(cfg: EvalConfig, need: dict[str, float], nthread: int = 0) -> ScenarioResult:
    return _graded(cfg, "payload", {"largest": ("payload", PAYLOAD_AXIS)}, need, nthread)


def run_rough(cfg: EvalConfig, need: dict[str, float], nthread: int = 0) -> ScenarioResult:
    return _graded(cfg, "rough", {"largest": ("rough", rough_axis(cfg.sim.robot))}, need, nthread)


def run_slope(cfg: EvalConfig, need: dict[str, float], nthread: int = 0) -> ScenarioResult:
    """Uphill and downhill, each searched on its own (the same pass rule: upright, and
    moving forward at the required speed)."""
    down = dataclasses.replace(SLOPE_AXIS, name="steepest descent", to_level=lambda x: -x)
    res = _graded(cfg, "slope", {"up": ("slope", SLOPE_AXIS), "down": ("slope", down)}, need, nthread)
    for d in res.thresholds.values():  # downhill angles reported as positive degrees
        t = d["down"]
        d["down"] = dataclasses.replace(t, value=-t.value, next=None if t.next is None else -t.next,
                                        held={-k: v for k, v in t.held.items()})
    return res


def run_push(cfg: EvalConfig, need: dict[str, float], nthread: int = 0,
             directions=tuple(pushes.DIRECTIONS)) -> ScenarioResult:
    """Pushes in each direction at :data:`cpg_mj.studies.pushes.PHASES` gait phases, the
    same kicks for every mode (see :mod:`cpg_mj.studies.pushes`)."""
    t0 = time.time()
    sim = _scenario_sim(cfg, pushes.run_seconds(cfg.sim.frequency_hz))
    mass = float(np.sum(check_run(sim)[1].body_mass))
    modes = list(cfg.modes)
    keeper = _Keeper()
    out: dict[str, dict[str, PushThreshold]] = {m.name: {} for m in modes}
    runs = 0
    for direction in directions:
        unit = np.asarray(pushes.DIRECTIONS[direction])

        def run_phases(asks, direction=direction, unit=unit):
            nonlocal runs
            scheds, sds, kicks = [], [], []
            for i, dv in asks:
                for p in range(pushes.PHASES):
                    scheds.append(modes[i])
                    sds.append(p % max(cfg.seeds, 1))
                    kicks.append([(pushes.push_step(p, sim.control_dt, sim.frequency_hz), dv * unit)])
            recs = simulate(sim, scheds, sds, nthread=nthread, kicks=kicks)
            runs += len(recs)
            res = []
            for j, (i, dv) in enumerate(asks):
                ok = []
                for p in range(pushes.PHASES):
                    rec = recs[j * pushes.PHASES + p]
                    passed = (run_passes(rec, modes[i], pushes.SETTLE_S, -math.inf)
                              and pushes.resumed_speed(rec) >= need[modes[i].name])
                    ok.append(passed)
                keeper.offer(modes[i].name, direction, dv, np.mean(ok) > 0.5, recs[j * pushes.PHASES])
                res.append(ok)
            return res

        for m, pt in zip(modes, pushes.search_direction(direction, len(modes), run_phases, mass)):
            out[m.name][direction] = pt
    return ScenarioResult("push", out, runs, time.time() - t0, keeper.recordings())


RUNNERS = {"push": run_push, "friction": run_friction, "slope": run_slope, "rough": run_rough,
           "payload": run_payload}


# ------------------------------------------------------------------------------ scores
SCORE_REFERENCE = {"push": 3.0, "friction": 0.8, "slope": 15.0, "rough": 0.05, "payload": 0.5}
"""The difficulty that scores 1 in each scenario (a threshold beyond it also scores 1):
push dv50 3 m/s, friction down to 0.2 (``1 - mu`` = 0.8), slope 15 deg, rough 5 cm,
payload half the robot's mass."""


def _clip01(v: float) -> float:
    return 0.0 if not math.isfinite(v) else float(min(max(v, 0.0), 1.0))


def scenario_scores(name: str, res: ScenarioResult) -> dict[str, float]:
    """A robustness score in [0, 1] per mode: the threshold over :data:`SCORE_REFERENCE`
    (push: the mean over the four directions of dv50; friction: ``1 - lowest``; slope:
    the mean of up and down); 0 when nothing held."""
    ref = SCORE_REFERENCE[name]
    out = {}
    for mode, d in res.thresholds.items():
        if name == "push":
            v = np.mean([_clip01(t.dv50_mps / ref) for t in d.values()])
        elif name == "friction":
            v = _clip01((1.0 - d["lowest"].value) / ref)
        elif name == "slope":
            v = np.mean([_clip01(d[k].value / ref) for k in ("up", "down")])
        else:
            v = _clip01(d["largest"].value / ref)
        out[mode] = float(v)
    return out


SCORE_RESOLUTION = {"push": PUSH_AXIS.resolution / SCORE_REFERENCE["push"],
                    "friction": FRICTION_AXIS.resolution / SCORE_REFERENCE["friction"],
                    "slope": SLOPE_AXIS.resolution / SCORE_REFERENCE["slope"],
                    "rough": ROUGH_RESOLUTION_M / SCORE_REFERENCE["rough"],
                    "payload": PAYLOAD_AXIS.resolution / SCORE_REFERENCE["payload"]}
"""Score of one resolution step of each scenario's search: thresholds closer than this are
not told apart. The overall selection's tie margin is their weighted mean (with the flat
run's largest 95% half-width of the total for ``flat``)."""


def select_scenario(scores: dict[str, float], margin: float = 0.0) -> dict:
    """The best mode(s): every mode within ``margin`` of the top score is in the tie (per
    scenario the margin is 0: thresholds are found at the search's resolution, so only
    equal values cannot be told apart; the overall uses :data:`SCORE_RESOLUTION`)."""
    top = max(scores.values())
    tie = sorted((m for m, v in scores.items() if v >= top - margin - 1e-12), key=lambda m: -scores[m])
    return {"selected": tie[0], "tie": tie, "decided": len(tie) == 1, "score": top, "margin": margin}


# ------------------------------------------------------------------------------ the suite
ROBUSTNESS_COLUMNS = (
    ("push", "+x", "push +x dv50 m/s"), ("push", "-x", "push -x dv50 m/s"), ("push", "+y", "push +y dv50 m/s"),
    ("push", "-y", "push -y dv50 m/s"), ("friction", "lowest", "lowest friction"), ("slope", "up", "slope up deg"),
    ("slope", "down", "slope down deg"), ("rough", "largest", "rough m"), ("payload", "largest", "payload x mass"),
)


def scenario_task(name: str, cfg: EvalConfig, need: dict[str, float], nthread: int = 0) -> ScenarioResult:
    """One scenario's search for the modes of ``cfg``: the unit of work sent to a worker
    (one mode per task: a mode's thresholds do not depend on the other modes)."""
    return RUNNERS[name](cfg, need, nthread=nthread)


def merge_results(name: str, parts: list[ScenarioResult], modes) -> ScenarioResult:
    """The per-mode results of one scenario as one, in the modes' order."""
    th = {}
    for p in parts:
        th.update(p.thresholds)
    rec = {}
    for p in parts:
        rec.update(p.recordings)
    return ScenarioResult(name, {m.name: th[m.name] for m in modes}, sum(p.runs for p in parts),
                          max((p.wall_s for p in parts), default=0.0), rec)


def _distributed(cfg: EvalConfig, names, need: dict, map_tasks) -> dict[str, ScenarioResult]:
    """Every scenario x mode as one task of ``map_tasks``, assembled per scenario."""
    tasks = [(n, dataclasses.replace(cfg, modes=(m,)), {m.name: need[m.name]})
             for n in names if n != "flat" for m in cfg.modes]
    parts = map_tasks(scenario_task, tasks)
    out = {}
    for n in names:
        if n != "flat":
            out[n] = merge_results(n, [p for (tn, _, _), p in zip(tasks, parts) if tn == n], cfg.modes)
    return out


def run_suite(results, scenarios, nthread: int = 0, weights: dict | None = None, say=None,
              recordings: dict | None = None, map_tasks=None) -> dict:
    """Every scenario of ``scenarios`` for the modes of an evaluation ``results`` (the flat
    run). Returns plain data: per scenario its thresholds, scores per mode in [0, 1],
    selection (with ties) and wall time; ``overall``: the weighted mean of the scenario
    scores (``weights``: scenario -> weight, default 1 each) and its selection.
    ``recordings``, if given, receives per scenario the held / failed recordings.
    ``map_tasks`` (``map_tasks(fn, argument tuples) -> results``, e.g. a Dask cluster's)
    runs each scenario x mode as one task; the thresholds are the same as run here."""
    cfg = results.config
    names = parse_scenarios(scenarios)
    weights = {n: 1.0 for n in names} if weights is None else {n: float(weights.get(n, 0.0)) for n in names}
    out: dict = {"scenarios": {}, "weights": weights}
    flat_scores = {r["name"]: float(r["score"]) for r in results.table}
    need = {r["name"]: required_speed(float(r["forward_speed_mps"])) for r in results.table}
    done = _distributed(cfg, names, need, map_tasks) if map_tasks is not None else {}
    for name in names:
        t0 = time.time()
        if name == "flat":
            scores = flat_scores
            sel = {"selected": results.selection.mode, "tie": list(results.tie or [results.selection.mode]),
                   "decided": bool(results.decision.decided) if results.decision else True,
                   "score": flat_scores[results.selection.mode]}
            out["scenarios"]["flat"] = {"scores": scores, "selection": sel, "thresholds": None,
                                        "runs": len(cfg.modes) * cfg.seeds, "wall_s": results.timing.get("simulate", 0.0)}
            continue
        if say and name not in done:
            say(f"scenario {name} ...")
        res = done[name] if name in done else RUNNERS[name](cfg, need, nthread=nthread)
        scores = scenario_scores(name, res)
        if recordings is not None:
            recordings[name] = res.recordings
        out["scenarios"][name] = {"scores": scores, "selection": select_scenario(scores), "thresholds": res.table(),
                                  "runs": res.runs, "wall_s": time.time() - t0}
        if say:
            say(f"scenario {name}: {res.runs} runs, {time.time() - t0:.1f} s")
    total_w = sum(weights.values()) or 1.0
    overall = {m.name: sum(weights[n] * out["scenarios"][n]["scores"][m.name] for n in names) / total_w
               for m in cfg.modes}
    flat_hw = [r["ci95"]["score"] for r in results.table if math.isfinite(r["ci95"]["score"])]
    res_of = dict(SCORE_RESOLUTION, flat=max(flat_hw) if len(flat_hw) == len(results.table) else 1.0)
    margin = sum(weights[n] * res_of[n] for n in names) / total_w
    out["overall"] = {"scores": overall, "selection": select_scenario(overall, margin), "tie_margin": margin}
    return out


def recording_file(scenario: str, key: str, mode: str, which: str) -> str:
    """The run folder's file for a kept scenario recording (``which``: held or failed)."""
    k = key.replace("+", "plus").replace("-", "minus")
    return f"recordings/scenarios/{scenario}_{k}_{mode}_{which}.npz"


def video_file(scenario: str, key: str, mode: str) -> str:
    """The run folder's video of a kept failed scenario run (with videos on)."""
    return recording_file(scenario, key, mode, "failed").replace("recordings/", "videos/").replace(".npz", ".mp4")


def threshold_text(scenario: str, t: dict) -> str:
    """One threshold as text: a push's ``dv50 [95% interval]``, else ``value [value, next)``."""
    def g(v):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"
    if scenario == "push":
        lo, hi = t["ci95"]
        return f"{g(t['dv50_mps'])} [{g(lo)}, {g(hi)}]"
    if t.get("limit_held"):
        return f"{g(t['value'])} (the sanity limit held)"
    return f"{g(t['value'])} [{g(t['value'])}, {g(t['next'])})"


def robustness_table(suite: dict) -> str:
    """The robustness table as Markdown: per mode each threshold with its bracket (a push:
    dv50 with its 95% interval)."""
    sc = suite["scenarios"]
    cols = [c for c in ROBUSTNESS_COLUMNS if c[0] in sc]
    modes = list(next(iter(sc.values()))["scores"])
    head = "| mode | " + " | ".join(c[2] for c in cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 1)]
    for m in modes:
        cells = [threshold_text(s, sc[s]["thresholds"][m][k]) for s, k, _ in cols]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def selection_lines(suite: dict) -> str:
    """One line per scenario and overall: the selected mode and whether it is a tie."""
    lines = []
    for name, d in list(suite["scenarios"].items()) + [("overall", suite["overall"])]:
        s = d["selection"]
        lines.append(f"{name}: {s['selected']}" + ("" if s["decided"] else f" (TIE: {', '.join(s['tie'])})"))
    return "\n".join(lines)


def heatmap(suite: dict, path) -> None:
    """Scenario x mode heat map of the scores in [0, 1]."""
    rows = list(suite["scenarios"]) + ["overall"]
    modes = list(suite["overall"]["scores"])
    a = np.array([[(suite["scenarios"].get(r) or suite["overall"])["scores"][m] for m in modes] for r in rows])
    fig, ax = plt.subplots(figsize=(1.1 * len(modes) + 2, 0.6 * len(rows) + 1.6))
    im = ax.imshow(a, cmap="viridis", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(modes)), modes, rotation=30)
    ax.set_yticks(range(len(rows)), rows)
    for i in range(len(rows)):
        for j in range(len(modes)):
            ax.text(j, i, f"{a[i, j]:.2f}", ha="center", va="center", color="w" if a[i, j] < 0.6 else "k", fontsize=8)
    fig.colorbar(im, ax=ax, label="score")
    ax.set_title("scores by scenario and mode\n(flat: total; others: threshold / hardest level)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def html_section(suite: dict, speed: dict | None, kept=()) -> str:
    """The robustness part of index.html."""

    e = html.escape
    md = robustness_table(suite).splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in md if not line.startswith("|---")]
    table = "<table>" + "".join(
        "<tr>" + "".join((f"<th>{e(c)}</th>" if i == 0 else f"<td>{e(c)}</td>") for c in row) + "</tr>"
        for i, row in enumerate(cells)) + "</table>"
    sel = "<br>".join(e(x) for x in selection_lines(suite).splitlines())
    sp = '<h2>Cost of transport against speed</h2><img src="plots/cot_speed.png" width="900">' if speed else ""
    links = []
    for name, d in suite["scenarios"].items():
        for m, by in (d.get("thresholds") or {}).items():
            for k in by:
                files = [(w, recording_file(name, k, m, w)) for w in ("held", "failed")
                         if recording_file(name, k, m, w) in kept]
                if video_file(name, k, m) in kept:
                    files.append(("video of the failure", video_file(name, k, m)))
                if files:
                    links.append(f"{e(name)} {e(k)} {e(m)}: " + ", ".join(
                        f'<a href="{e(f)}">{w}</a>' for w, f in files))
    rec = ("<details><summary>Recordings of the hardest level that held and the easiest that failed (and "
           "videos of the failures)"
           "</summary>" + "<br>".join(links) + "</details>") if links else ""
    return (f'<h2>Robustness</h2><p>Thresholds per mode, [last level that held, first that failed); pushes: '
            f'dv50 (half the gait phases fail) [95% interval].</p>{table}{rec}'
            f'<p><b>Selection per scenario</b><br>{sel}</p><img src="plots/scenario_heatmap.png" width="800">{sp}')
