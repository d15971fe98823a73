"""Scenarios: what each mode survives, not only how it walks on flat ground.

Tokiwa & Yamakawa leave the criteria of their section 5 open ("based on some evaluation
criteria, e.g. energy consumption"); locomotion work measures stability as what a robot
survives. Each scenario runs every mode x seed x level in one :class:`mujoco.batch.Batch`
(per-simulation models through ``Batch.set_models``; velocity kicks written to the
batch's ``qvel`` between rollout chunks), then reads off a *threshold* per mode:

``flat``
    Today's evaluation (:func:`cpg_mj.selection.evaluation.run_evaluation`).
``push``
    A velocity kick as mujoco_playground's push: after :data:`SETTLE_S` plus a random
    fraction of a gait cycle (so a random time and gait phase), the torso's free-joint
    linear velocity changes by ``dv`` (world frame), fore-aft (random sign) or lateral
    (random sign), in :data:`PUSH_REPLICAS` replicas per magnitude (replica r uses seed r).
    A magnitude *holds* when at least :data:`PUSH_MIN_UPRIGHT` replicas stay upright
    to the end (:data:`PUSH_AFTER_S` after the kick). The *recoverable push* is the
    largest ``dv`` such that it and every smaller magnitude tried hold. Coarse to fine:
    first :data:`PUSH_COARSE` (0.5 m/s steps to 3 m/s), then 0.1 m/s steps between the
    last coarse magnitude that held and the first that did not, in a second batch; the
    resolution is 0.1 m/s. Recordings carry ``push_time_s`` and ``push_dv_mps``.
``friction``
    Every geom's sliding friction set to each level of :data:`FRICTION_LEVELS` (MuJoCo
    takes the larger coefficient of a pair, so the floor contact uses the level). A level
    holds when every seed stays upright and advances; the threshold is the lowest level
    such that it and every higher level hold.
``slope``
    Gravity tilted by the slope angle about the lateral (y) axis, so the floor plane *is*
    the slope and ``forward`` (along world x) and ``height`` (along world z) are measured
    in the slope frame with no change to the metrics. Uphill (gravity pulls backwards)
    holds when every seed stays upright and advances (climbs); downhill when every seed
    stays upright. Thresholds: the steepest angle such that it and every gentler one hold.
``rough``
    A seeded random heightfield (:func:`heightfield`: uniform heights on a 5 cm grid over
    10 m x 4 m, a flat 0.8 m x 0.6 m patch under the start) of amplitude ``a`` each
    level of :data:`ROUGH_LEVELS_M`: heights uniform in ``[-a, a]`` about the floor's
    height (peak to peak ``2a``, up to 10 cm), compiled in place; the plane floor is
    compiled 1 m down, under the field. Holds when every seed stays upright; threshold the largest.
``payload``
    Mass added to the torso, as a fraction of the robot's mass (:data:`PAYLOAD_LEVELS`,
    inertia scaled with it). Holds when every seed stays upright and advances.

Every threshold comes with the bracket it was found in: ``[threshold, next level
tried]`` (the value lies between the last level that held and the first that did not;
``next`` is None when every level held). This is the threshold's interval: the
search's resolution, with the replicas' or seeds' pass rule above.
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
from cpg_mj.metrics.physics import detect_fall
from cpg_mj.output.plots import plt, save_figure
from cpg_mj.robots.spec import RobotSpec
from cpg_mj.selection.config import EvalConfig, parse_scenarios
from cpg_mj.sim.backends import apply_physics_overrides, check_run
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.util.errors import ParameterError

SETTLE_S = 2.0
"""Time before any kick, and the metrics' window start in the scenarios, s."""

SCENARIO_SECONDS = 8.0
"""Length of the friction, slope, rough and payload runs, s (6 s after settling)."""

PUSH_AFTER_S = 4.0
"""How long a kicked robot must stay upright after the kick, s."""

PUSH_REPLICAS = 5
PUSH_MIN_UPRIGHT = 4
PUSH_COARSE = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
PUSH_FINE_STEP = 0.1

FRICTION_LEVELS = (1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2)
SLOPE_LEVELS_DEG = (3.0, 6.0, 9.0, 12.0, 15.0)
ROUGH_LEVELS_M = (0.01, 0.02, 0.03, 0.04, 0.05)
PAYLOAD_LEVELS = (0.1, 0.2, 0.3, 0.4, 0.5)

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
@dataclasses.dataclass(frozen=True)
class Threshold:
    """A mode's threshold in one scenario.

    Attributes:
        value: the threshold (the last level that held; the scenario's base value
            (0 push, 0 slope, 0 rough, 0 payload, no friction) when the first level failed).
        next: the first level tried that did not hold (the bracket's other end), or None.
        held: ``{level: fraction of runs that passed}`` over every level tried.
        unit: the value's unit.
    """

    value: float
    next: float | None
    held: dict[float, float]
    unit: str

    def to_dict(self) -> dict:
        return {"value": self.value, "next": self.next, "unit": self.unit,
                "held": {repr(k): v for k, v in self.held.items()}}


def threshold(levels, passed: dict[float, bool], frac: dict[float, float], base: float, unit: str) -> Threshold:
    """The last of ``levels`` (in the order of difficulty) such that it and every easier
    level passed."""
    value, nxt = base, None
    for lv in levels:
        if passed[lv]:
            value = lv
        else:
            nxt = lv
            break
    return Threshold(float(value), None if nxt is None else float(nxt), {float(k): float(v) for k, v in frac.items()}, unit)


@dataclasses.dataclass
class ScenarioResult:
    """One scenario over every mode: thresholds (per mode, and per direction for push and slope)."""

    name: str
    thresholds: dict[str, dict[str, Threshold]]  # mode -> key -> Threshold
    runs: int
    wall_s: float
    recordings: dict | None = None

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


def _pass_rows(cfg, sim, modes, seeds, models, need_advance, kicks=None, nthread=0):
    recs = simulate(sim, [m for m in modes for _ in seeds], [s for _ in modes for s in seeds],
                    nthread=nthread, models=models, kicks=kicks)
    out = []
    for j, rec in enumerate(recs):
        m = modes[j // len(seeds)]
        if need_advance:
            met = compute_metrics(rec, intended_lags=m.intended_lags, standing_height=rec.standing_height,
                                  hip_height=rec.hip_height, settle=min(SETTLE_S, sim.seconds - 1.0))
            ok = met.upright and met.advancing and met.forward_speed_mps > 0
        else:
            ok = detect_fall(rec, rec.standing_height)[0] is None
        out.append((ok, rec))
    return out


def run_levels(cfg: EvalConfig, kind: str, levels, need_advance, nthread: int = 0, keep: bool = False):
    """Every mode x seed x level of one kind in one batch; ``{mode: {level: (passed, fraction)}}``."""
    robot = cfg.sim.robot
    sim = _scenario_sim(cfg, SCENARIO_SECONDS, kind)
    if kind == "rough":
        bases = {lv: rough_base_model(robot, lv) for lv in levels}
        for b in bases.values():
            apply_physics_overrides(b, robot, sim)
    else:
        base = check_run(sim)[1]
        bases = {lv: base for lv in levels}
    modes, seeds = list(cfg.modes), cfg.seed_list
    cache = {}
    models, cases = [], []
    for lv in levels:
        for m in modes:
            for s in seeds:
                key = (lv, s if kind == "rough" else 0)
                if key not in cache:
                    cache[key] = level_model(bases[lv], robot, kind, lv, seed=s)
                models.append(cache[key])
                cases.append((lv, m.name, s))
    # one batch: order (level, mode, seed); run through simulate with the modes repeated per level
    big_modes = [m for _ in levels for m in modes]
    flat = _pass_rows(cfg, sim, big_modes, seeds, models,
                      need_advance if not callable(need_advance) else True, nthread=nthread)
    res: dict[str, dict[float, list[bool]]] = {m.name: {lv: [] for lv in levels} for m in modes}
    recs = {}
    for (lv, name, s), (ok, rec) in zip(cases, flat):
        if callable(need_advance):
            ok = need_advance(lv, rec, ok)
        res[name][lv].append(bool(ok))
        if keep:
            recs[(name, lv, s)] = rec
    return res, recs


def _summarize_levels(res, levels, base, unit, min_pass=None):
    out = {}
    for name, by in res.items():
        frac = {lv: float(np.mean(v)) for lv, v in by.items()}
        passed = {lv: (all(v) if min_pass is None else sum(v) >= min_pass) for lv, v in by.items()}
        out[name] = threshold(levels, passed, frac, base, unit)
    return out


def _run_level_scenario(cfg: EvalConfig, name: str, levels, flag: bool, base: float, unit: str, key: str,
                        nthread: int) -> ScenarioResult:
    """One graded scenario: every level x mode x seed in one batch, its threshold per mode."""
    t0 = time.time()
    res, _ = run_levels(cfg, name, levels, flag, nthread)
    th = _summarize_levels(res, levels, base, unit)
    return ScenarioResult(name, {m: {key: t} for m, t in th.items()},
                          len(levels) * len(cfg.modes) * cfg.seeds, time.time() - t0)


def run_friction(cfg: EvalConfig, nthread: int = 0) -> ScenarioResult:
    return _run_level_scenario(cfg, "friction", FRICTION_LEVELS, True, math.nan, "friction coefficient",
                               "lowest", nthread)


def run_payload(cfg: EvalConfig, nthread: int = 0) -> ScenarioResult:
    return _run_level_scenario(cfg, "payload", PAYLOAD_LEVELS, True, 0.0, "fraction of robot mass",
                               "largest", nthread)


def run_rough(cfg: EvalConfig, nthread: int = 0) -> ScenarioResult:
    return _run_level_scenario(cfg, "rough", ROUGH_LEVELS_M, False, 0.0, "m amplitude (heights in [-a, a])",
                               "largest", nthread)


def run_slope(cfg: EvalConfig, nthread: int = 0) -> ScenarioResult:
    """Uphill (climbs: upright and advancing) and downhill (upright) in one batch."""
    t0 = time.time()
    levels = tuple(SLOPE_LEVELS_DEG) + tuple(-a for a in SLOPE_LEVELS_DEG)

    def rule(lv, rec, ok_advancing):
        return ok_advancing if lv > 0 else detect_fall(rec, rec.standing_height)[0] is None

    res, _ = run_levels(cfg, "slope", levels, rule, nthread)
    up = {m: {lv: v for lv, v in by.items() if lv > 0} for m, by in res.items()}
    down = {m: {-lv: v for lv, v in by.items() if lv < 0} for m, by in res.items()}
    th_up = _summarize_levels(up, SLOPE_LEVELS_DEG, 0.0, "deg")
    th_down = _summarize_levels(down, SLOPE_LEVELS_DEG, 0.0, "deg")
    return ScenarioResult("slope", {m: {"up": th_up[m], "down": th_down[m]} for m in res},
                          len(levels) * len(cfg.modes) * cfg.seeds, time.time() - t0)


def push_plan(cfg: EvalConfig, mags, direction: str, replicas: int = PUSH_REPLICAS):
    """Kicks of one push batch, order (magnitude, mode, replica): ``(seeds, kicks)``."""
    dt = cfg.sim.control_dt
    settle_k = int(round(SETTLE_S / dt))
    cycle_k = max(1, int(round(1.0 / (cfg.sim.frequency_hz * dt))))
    seeds, kicks = [], []
    for mag in mags:
        for mi, _ in enumerate(cfg.modes):
            for r in range(replicas):
                rng = np.random.default_rng([r, mi, int(round(mag * 1000)), 0 if direction == "fore-aft" else 1])
                k = settle_k + int(rng.integers(0, cycle_k))
                sign = 1.0 if rng.random() < 0.5 else -1.0
                dv = np.zeros(3)
                dv[0 if direction == "fore-aft" else 1] = sign * mag
                seeds.append(r)
                kicks.append([(k, dv)])
    return seeds, kicks


def _push_batch(cfg, mags, direction, nthread, replicas=PUSH_REPLICAS):
    sim = _scenario_sim(cfg, SETTLE_S + 1.0 / cfg.sim.frequency_hz + PUSH_AFTER_S)
    seeds, kicks = push_plan(cfg, mags, direction, replicas)
    scheds = [m for _ in mags for m in cfg.modes for _ in range(replicas)]
    recs = simulate(sim, scheds, seeds, nthread=nthread, kicks=kicks)
    out: dict[str, dict[float, list[bool]]] = {m.name: {mag: [] for mag in mags} for m in cfg.modes}
    j = 0
    for mag in mags:
        for m in cfg.modes:
            for _ in range(replicas):
                out[m.name][mag].append(detect_fall(recs[j], recs[j].standing_height)[0] is None)
                j += 1
    return out, recs


def run_push(cfg: EvalConfig, nthread: int = 0, coarse=PUSH_COARSE, fine_step=PUSH_FINE_STEP,
             replicas: int = PUSH_REPLICAS, min_upright: int = PUSH_MIN_UPRIGHT) -> ScenarioResult:
    """Recoverable push fore-aft and lateral, coarse then fine (two batches per direction...
    both directions share each batch's call order: coarse batch, then fine batch)."""
    t0 = time.time()
    thresholds: dict[str, dict[str, Threshold]] = {m.name: {} for m in cfg.modes}
    nruns = 0
    for direction in ("fore-aft", "lateral"):
        res, _ = _push_batch(cfg, coarse, direction, nthread, replicas)
        nruns += len(coarse) * len(cfg.modes) * replicas
        coarse_th = _summarize_levels(res, coarse, 0.0, "m/s", min_pass=min_upright)
        fine: set[float] = set()
        for th in coarse_th.values():
            if th.next is not None:
                lo = th.value
                k = 1
                while lo + k * fine_step < th.next - 1e-9:
                    fine.add(round(lo + k * fine_step, 6))
                    k += 1
        fine_mags = tuple(sorted(fine))
        if fine_mags:
            res_f, _ = _push_batch(cfg, fine_mags, direction, nthread, replicas)
            nruns += len(fine_mags) * len(cfg.modes) * replicas
            for name in res:
                res[name].update(res_f[name])
        for name, by in res.items():
            mags = tuple(sorted(by))
            frac = {mg: float(np.mean(v)) for mg, v in by.items()}
            passed = {mg: sum(v) >= min_upright for mg, v in by.items()}
            thresholds[name][direction] = threshold(mags, passed, frac, 0.0, "m/s")
    return ScenarioResult("push", thresholds, nruns, time.time() - t0)


RUNNERS = {"push": run_push, "friction": run_friction, "slope": run_slope, "rough": run_rough,
           "payload": run_payload}


# ------------------------------------------------------------------------------ scores
def scenario_scores(name: str, res: ScenarioResult) -> dict[str, float]:
    """A robustness score in [0, 1] per mode for a scenario: the threshold over the
    hardest level (push: mean of fore-aft and lateral over 3 m/s; friction: (1 - lowest)
    / (1 - 0.2), 0 when even 1.0 fails; slope: mean of up and down over 15 deg; rough:
    over 5 cm; payload: over 50%)."""
    out = {}
    for mode, d in res.thresholds.items():
        if name == "push":
            v = np.mean([min(d[k].value / 3.0, 1.0) for k in ("fore-aft", "lateral")])
        elif name == "friction":
            low = d["lowest"].value
            v = 0.0 if math.isnan(low) else (FRICTION_LEVELS[0] - low) / (FRICTION_LEVELS[0] - FRICTION_LEVELS[-1])
        elif name == "slope":
            v = np.mean([d[k].value / SLOPE_LEVELS_DEG[-1] for k in ("up", "down")])
        elif name == "rough":
            v = d["largest"].value / ROUGH_LEVELS_M[-1]
        else:
            v = d["largest"].value / PAYLOAD_LEVELS[-1]
        out[mode] = float(v)
    return out


SCORE_RESOLUTION = {"push": PUSH_FINE_STEP / 3.0 / 2, "friction": 0.1 / (FRICTION_LEVELS[0] - FRICTION_LEVELS[-1]),
                    "slope": (SLOPE_LEVELS_DEG[1] - SLOPE_LEVELS_DEG[0]) / SLOPE_LEVELS_DEG[-1] / 2,
                    "rough": (ROUGH_LEVELS_M[1] - ROUGH_LEVELS_M[0]) / ROUGH_LEVELS_M[-1],
                    "payload": (PAYLOAD_LEVELS[1] - PAYLOAD_LEVELS[0]) / PAYLOAD_LEVELS[-1]}
"""Score of one level step of each scenario's search: thresholds closer than this are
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
    ("push", "fore-aft", "push fore-aft m/s"), ("push", "lateral", "push lateral m/s"),
    ("friction", "lowest", "lowest friction"), ("slope", "up", "slope up deg"),
    ("slope", "down", "slope down deg"), ("rough", "largest", "rough m"), ("payload", "largest", "payload x mass"),
)


def run_suite(results, scenarios, nthread: int = 0, weights: dict | None = None, say=None) -> dict:
    """Every scenario of ``scenarios`` for the modes of an evaluation ``results`` (the flat
    run). Returns plain data: per scenario its thresholds, scores per mode in [0, 1],
    selection (with ties) and wall time; ``overall``: the weighted mean of the scenario
    scores (``weights``: scenario -> weight, default 1 each) and its selection."""
    cfg = results.config
    names = parse_scenarios(scenarios)
    weights = {n: 1.0 for n in names} if weights is None else {n: float(weights.get(n, 0.0)) for n in names}
    out: dict = {"scenarios": {}, "weights": weights}
    flat_scores = {r["name"]: float(r["score"]) for r in results.table}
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
        if say:
            say(f"scenario {name} ...")
        res = RUNNERS[name](cfg, nthread=nthread)
        scores = scenario_scores(name, res)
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


def robustness_table(suite: dict) -> str:
    """The robustness table as Markdown: per mode each threshold with its bracket."""
    sc = suite["scenarios"]
    cols = [c for c in ROBUSTNESS_COLUMNS if c[0] in sc]
    modes = list(next(iter(sc.values()))["scores"])
    head = "| mode | " + " | ".join(c[2] for c in cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 1)]
    for m in modes:
        cells = []
        for s, k, _ in cols:
            t = sc[s]["thresholds"][m][k]
            v, n = t["value"], t["next"]
            txt = "none" if isinstance(v, float) and math.isnan(v) else f"{v:g}"
            cells.append(txt + (f" [{v if not math.isnan(v) else '-'}, {n:g})" if n is not None else " (all held)"))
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


def html_section(suite: dict, speed: dict | None) -> str:
    """The robustness part of index.html."""

    e = html.escape
    md = robustness_table(suite).splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in md if not line.startswith("|---")]
    table = "<table>" + "".join(
        "<tr>" + "".join((f"<th>{e(c)}</th>" if i == 0 else f"<td>{e(c)}</td>") for c in row) + "</tr>"
        for i, row in enumerate(cells)) + "</table>"
    sel = "<br>".join(e(x) for x in selection_lines(suite).splitlines())
    sp = '<h2>Cost of transport against speed</h2><img src="plots/cot_speed.png" width="900">' if speed else ""
    return (f'<h2>Robustness</h2><p>Thresholds per mode, [last level that held, first that did not).</p>{table}'
            f'<p><b>Selection per scenario</b><br>{sel}</p><img src="plots/scenario_heatmap.png" width="800">{sp}')
