"""Every setting lives in a configuration dataclass: the CLI flags are generated from the
fields (default, bounds, help), the studies take their configuration objects, and the
configuration hash covers every field."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import cpg_mj
from cpg_mj.cli import build_parser
from cpg_mj.cli.commands import eval_config_from_args
from cpg_mj.cli.options import FIELD_BOUNDS, cpg_params_from_args, field_of, settings_from_args
from cpg_mj.network.params import DEAD_ZONES, CPGParams
from cpg_mj.output.provenance import config_dict, config_hash, robot_identity
from cpg_mj.robots.legs import SHAPES, LegMapping
from cpg_mj.robots.registry import get_robot
from cpg_mj.scale.grid import parse_grid
from cpg_mj.selection import config, terms
from cpg_mj.selection.config import EvalConfig, paper_modes
from cpg_mj.selection.scoring import Weights
from cpg_mj.sim.config import SimConfig
from cpg_mj.studies import drive as dr
from cpg_mj.studies import transitions as tr
from cpg_mj.studies.tune_config import TuneConfig, tune_config
from cpg_mj.util.errors import CpgMjError
from cpg_mj.util.validation import format_value

BASES = {"signals": ["--schedule", "0:trot", "--steps", "10", "--out", "x.npz"],
         "simulate": ["--mode", "trot", "--out", "x.npz"], "evaluate": [], "transitions": [], "drive": [],
         "paper": [], "tune": []}


def _built(command: str, args):
    """The configuration objects a command builds from its parsed flags, by class."""
    if command in ("signals", "paper"):
        return {CPGParams: cpg_params_from_args(args)}
    if command == "simulate":
        sim = config.apply_sim(None, settings_from_args(args))
        return {SimConfig: sim, CPGParams: sim.cpg, LegMapping: sim.mapping}
    if command == "evaluate":
        cfg = eval_config_from_args(args)
        return {EvalConfig: cfg, SimConfig: cfg.sim, CPGParams: cfg.sim.cpg, LegMapping: cfg.sim.mapping}
    make = {"transitions": tr.transitions_config, "tune": tune_config}.get(command, dr.drive_config)
    study = make(settings_from_args(args))
    return {type(study): study, SimConfig: study.sim, CPGParams: study.sim.cpg, LegMapping: study.sim.mapping}


def _generated():
    """(command, action) for every flag generated from a dataclass field."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    out = []
    for command, p in sub.choices.items():
        for a in p._actions:
            if hasattr(a, "field_class"):
                out.append((command, a))
    return out


def _outside(bounds: dict, integer: bool) -> list:
    """Values just outside each bound, and the bound each one must name."""
    out = []
    step = 1 if integer else 0.5
    for kind, b in bounds.items():
        if kind in ("gt", "lt"):
            out.append((b, b))
        elif kind == "ge":
            out.append((b - step, b))
        elif kind == "le":
            out.append((b + step if integer else b * 2 + 1, b))
    return out


GENERATED = _generated()


def test_the_flags_of_every_configuration_are_generated():
    flags = {(c, a.option_strings[0]) for c, a in GENERATED}
    for command in ("simulate", "evaluate", "transitions"):
        assert {(command, "--frequency"), (command, "--A"), (command, "--tau"), (command, "--knee-lift")} <= flags
    assert {("evaluate", "--seconds"), ("evaluate", "--seeds"), ("transitions", "--phases"),
            ("transitions", "--blend"), ("transitions", "--safe-cycles"), ("drive", "--dwell"),
            ("drive", "--max-rate"), ("drive", "--thresholds"), ("drive", "--course"), ("drive", "--kp"),
            ("drive", "--command"), ("drive", "--seconds"), ("signals", "--dead-zone")} <= flags
    # every field of the two study configurations that had a flag has one now
    for cls, command in ((tr.TransitionsConfig, "transitions"), (dr.DriveConfig, "drive"), (TuneConfig, "tune")):
        flagged = {f.name for f in dataclasses.fields(cls) if "flag" in f.metadata}
        assert flagged == {a.field_name for c, a in GENERATED if c == command and a.field_class is cls}


@pytest.mark.parametrize("command,action", GENERATED, ids=[f"{c} {a.option_strings[0]}" for c, a in GENERATED])
def test_generated_flag_default_help_and_bounds_come_from_the_field(command, action):
    cls, name = action.field_class, action.field_name
    f = field_of(cls, name)
    assert action.field_default == f.default and action.default is None
    assert f.metadata["help"] in action.help and "default:" in action.help
    built = _built(command, build_parser().parse_args([command, *BASES[command]]))[cls]
    expected = f.default
    if name == "modes":
        expected = paper_modes()
    elif cls is LegMapping:
        expected = getattr(get_robot("quadruped").mapping, name)
    if not (cls is dr.DriveConfig and name == "seconds"):
        assert getattr(built, name) == expected
    bounds = {k: v for k, v in FIELD_BOUNDS[cls].get(name, {}).items() if k != "integer"}
    integer = FIELD_BOUNDS[cls].get(name, {}).get("integer", False)
    if action.choices:
        with pytest.raises(CpgMjError, match="invalid choice"):
            build_parser().parse_args([command, *BASES[command], action.option_strings[0], "nope"])
    for value, bound in _outside(bounds, integer):
        text = str(value) if not isinstance(f.default, tuple) else f"{f.default[0]},{value}"
        with pytest.raises(CpgMjError) as e:
            build_parser().parse_args([command, *BASES[command], action.option_strings[0], text])
        msg = str(e.value)
        assert "\n" not in msg and format_value(bound) in msg and action.option_strings[0] in msg, msg


def test_the_study_configurations_are_set_by_set_config_file_and_python(tmp_path):
    p = build_parser()
    f = tmp_path / "t.toml"
    f.write_text("frequency_hz = 2.5\n[transitions]\nphases = 2\nseeds = 1\nmodes = ['trot', 'bound']\n")
    args = p.parse_args(["transitions", "--config", str(f), "--set", "transitions.blend_cycles=1", "--after", "5"])
    tc = tr.transitions_config(settings_from_args(args))
    py = cpg_mj.TransitionsConfig(sim=SimConfig(frequency_hz=2.5), modes=("trot", "bound"), phases=2, seeds=1,
                                  blend_cycles=1.0, after_s=5.0)
    assert tc == py and tc.replace(**{"transitions.phases": 3}).phases == 3
    with pytest.raises(CpgMjError, match="given both"):
        settings_from_args(p.parse_args(["transitions", "--set", "transitions.phases=2", "--phases", "3"]))
    with pytest.raises(CpgMjError, match="did you mean 'transitions.phases'"):
        settings_from_args(p.parse_args(["transitions", "--set", "transitions.phase=2"]))
    d = tmp_path / "d.toml"
    d.write_text('command = "0:0.1,5:0.3"\n[drive]\ndwell_s = 1.5\nthresholds = [0.1, 0.3]\n')
    dc = dr.drive_config(settings_from_args(p.parse_args(["drive", "--config", str(d), "--seeds", "2"])))
    assert (dc.command, dc.dwell_s, dc.thresholds, dc.seeds, dc.sim.seconds) == ("0:0.1,5:0.3", 1.5, (0.1, 0.3), 2, 20.0)
    assert dc == cpg_mj.DriveConfig(command="0:0.1,5:0.3", dwell_s=1.5, thresholds=(0.1, 0.3), seeds=2)
    for bad, needle in (({"drive.kp": 20}, "kp must be <= 10"),
                        ({"drive.command": "0:0.1,5:0"}, "must be > 0 m/s"),
                        ({"drive.thresholds": [0.5, 0.2]}, "v1 < v2"),
                        ({"drive.seconds": 20, "drive.command": "0:0.1,30:0.2"}, "not before the end"),
                        ({"drive.course": ""}, "course must be a file path")):
        with pytest.raises(CpgMjError, match=needle):
            dr.drive_config(bad)


def _other(v, name=""):
    """A different valid value of a configuration field."""
    special = {"robot": "dmc-quadruped", "modes": ("trot", "walk"), "scenarios": ("payload",),
               "scenario_weights": (("payload", 2.0),), "friction": 0.8, "tau": 2.0,
               "hip_radius_cap": 1.1}
    choices = {"dead_zone": DEAD_ZONES, "shape": SHAPES}
    if name in special:
        return special[name]
    if name in choices:
        return next(c for c in choices[name] if c != v)
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return v + 1
    if isinstance(v, float):
        return v * 0.5 if v else 0.5
    if isinstance(v, tuple):
        return (_other(v[0]),) + v[1:]
    if dataclasses.is_dataclass(v):
        first = dataclasses.fields(v)[0].name
        return dataclasses.replace(v, **{first: _other(getattr(v, first), first)})
    raise AssertionError(f"no other value for {name} = {v!r}")


@pytest.mark.parametrize("cls,path", [(EvalConfig, ()), (SimConfig, ("sim",)), (CPGParams, ("sim", "cpg")),
                                      (LegMapping, ("sim", "mapping")), (Weights, ("weights",))])
def test_changing_any_field_changes_the_config_hash(cls, path):
    base = EvalConfig(sim=SimConfig(seconds=10.0))
    h0 = config_hash(base)
    inner = base
    for p in path:
        inner = getattr(inner, p)
    for f in dataclasses.fields(cls):
        changed = dataclasses.replace(inner, **{f.name: _other(getattr(inner, f.name), f.name)})
        for depth in range(len(path) - 1, -1, -1):  # rebuild the nesting from the inside out
            owner = base
            for p in path[:depth]:
                owner = getattr(owner, p)
            changed = dataclasses.replace(owner, **{path[depth]: changed})
        assert config_hash(changed) != h0, f"{cls.__name__}.{f.name}"
        assert json.dumps(config_dict(changed), sort_keys=True) != json.dumps(config_dict(base), sort_keys=True)


def test_a_sweep_with_scenarios_has_other_point_hashes():
    flat = parse_grid({"fixed": {"seconds": 4}, "sweep": {"cpg.k": [1.0, 2.0]}})
    payload = parse_grid({"fixed": {"seconds": 4, "scenarios": ["payload"]}, "sweep": {"cpg.k": [1.0, 2.0]}})
    weighted = parse_grid({"fixed": {"seconds": 4, "scenarios": ["payload"],
                                     "scenario_weights": [["payload", 2.0]]}, "sweep": {"cpg.k": [1.0, 2.0]}})
    hashes = [{p.hash for p in g.points} for g in (flat, payload, weighted)]
    assert all(len(h) == 2 for h in hashes)
    assert not hashes[0] & hashes[1] and not hashes[1] & hashes[2] and not hashes[0] & hashes[2]
    assert payload.points[0].config_json["scenarios"] == ["payload"]


def test_the_robot_enters_the_hash_through_robot_identity():
    spec = dataclasses.replace(get_robot("quadruped"), name="my-quadruped")
    ident = robot_identity(spec)  # by content: the name and the file and model hashes
    assert ident["name"] == "my-quadruped" and len(ident["compiled_model_sha256"]) == 64
    assert list(ident["files"]["description"]) == ["quadruped.toml"]
    assert config_dict(SimConfig(robot=spec))["robot"] == ident
    assert robot_identity(get_robot("quadruped"))["name"] == "quadruped"


# ------------------------------------------------------------------------------ score terms
def _old_energy(cot):
    if not (isinstance(cot, (int, float, np.number)) and math.isfinite(cot)):
        return 0.0
    return float(1.0 / (1.0 + max(cot, 0.0) / terms.COT_REF))


def _old_speed(v, advancing=True):
    if not advancing or math.isnan(v) or v <= 0:
        return 0.0
    if math.isinf(v):
        return 1.0
    return float(v / (v + terms.SPEED_REF_MPS))


def _old_gait(e):
    if math.isnan(e):
        return 0.0
    return float(min(max(1.0 - e / terms.GAIT_ERROR_ZERO_CYCLES, 0.0), 1.0))


GRID = [0.0, -0.0, -1.0, 5e-324, 1e-300, 1e-12, 0.1, 0.25, 0.3, 1.0, 3.0, 1e6, 1e300, math.inf, -math.inf,
        math.nan] + list(np.linspace(-1.0, 5.0, 601))


def test_tolerance_terms_equal_the_closed_formulas():
    for x in GRID:
        assert terms.energy_term(x) == _old_energy(x), x  # reciprocal sigmoid: the same arithmetic
        assert terms.gait_term(x) == _old_gait(x), x  # linear sigmoid: the same arithmetic
        assert abs(terms.speed_term(x) - _old_speed(x)) <= 1e-12, x  # a tolerance of the pace 1 / v
        assert terms.speed_term(x, advancing=False) == 0.0
    assert terms.energy_term(terms.COT_REF) == 0.5 and terms.speed_term(terms.SPEED_REF_MPS) == 0.5
    assert terms.gait_term(terms.GAIT_ERROR_ZERO_CYCLES) == 0.0 and terms.speed_term(math.inf) == 1.0
