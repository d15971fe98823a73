"""The library face: the public API, one configuration, one Recording, one serializer."""

import dataclasses
import json
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

import cpg_mj
from cpg_mj.cli import main
from cpg_mj.output.provenance import config_dict, config_hash
from cpg_mj.selection import config
from cpg_mj.selection.config import EvalConfig
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.recording import Recording
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError, ParameterError

ROOT = Path(__file__).resolve().parent.parent
WALK_TROT = (ROOT / "cpg_mj" / "data" / "paper_constraints.toml").read_text() + """
# ... plus CPG2 = -x_R and c32 != -1: of the paper's 8 only walk and trot remain
[[constraint]]
kind = "fixed"
cpg = 2
c = [-1, 0]

[[constraint]]
kind = "linear"
expr = "c32 != -1"
"""


def test_everything_in_all_is_importable_from_the_package():
    for name in cpg_mj.__all__:
        assert hasattr(cpg_mj, name), name
    for name in ("evaluate", "write_run", "simulate", "get_robot", "RobotSpec", "CPGParams", "CPGNetwork",
                 "Recording", "EvalConfig", "enumerate_modes", "PAPER_CONSTRAINTS", "TransitionMatrix"):
        assert name in cpg_mj.__all__


def _readme_python_blocks():
    text = (ROOT / "README.md").read_text()
    section = text.split("## From Python", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_readme_from_python_snippets_run(tmp_path, monkeypatch):
    blocks = _readme_python_blocks()
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for code in blocks:
        exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - the README's own examples
    assert isinstance(ns["results"], cpg_mj.Results)
    assert (tmp_path / "results" / "my-run" / "manifest.json").is_file()


@pytest.fixture(scope="module")
def api_and_cli(tmp_path_factory):
    """The API's results and the scores.json of the same evaluation from the CLI."""
    out = tmp_path_factory.mktemp("cli") / "run"
    # three modes (a ranking to compare) and the shortest run: the same evaluation both ways is the point
    assert main(["evaluate", "--seconds", "3", "--seeds", "1", "--set", 'modes=["walk", "trot", "bound"]',
                 "--no-video", "--quiet", "--out", str(out)]) == 0
    r = cpg_mj.evaluate(seconds=3, seeds=1, modes=["walk", "trot", "bound"])
    return r, json.loads((out / "scores.json").read_text()), out


def test_api_table_equals_the_cli_scores_json(api_and_cli):
    r, scores, _ = api_and_cli
    assert r.selected == scores["selected"]
    assert io.json_safe(r.table) == scores["modes"]  # every key, every number, the ranking
    assert list(r.pareto) == scores["pareto"]
    assert sorted(r.recordings) == sorted(r.metrics) == sorted(m["name"] for m in scores["modes"])
    rec = r.recordings["trot"][0]
    assert isinstance(rec, Recording) and rec.seed == 0 and rec.robot == "quadruped"
    assert math.isclose(r.metrics["trot"][0].forward_speed_mps,
                        next(m for m in r.table if m["name"] == "trot")["forward_speed_mps"])


def test_write_run_writes_what_the_cli_writes(api_and_cli, tmp_path):
    r, scores, cli_out = api_and_cli
    out = cpg_mj.write_run(r, tmp_path / "api-run", video=False, progress=False)
    mine = json.loads((out / "scores.json").read_text())
    assert mine["modes"] == scores["modes"] and mine["selected"] == scores["selected"]
    assert (out / "scores.csv").read_text() == (cli_out / "scores.csv").read_text()
    man = json.loads((out / "manifest.json").read_text())
    cli_man = json.loads((cli_out / "manifest.json").read_text())
    assert man["config_hash"] == cli_man["config_hash"] == config_hash(r.config)
    for name in scores["modes"]:
        assert (out / "recordings" / f"{name['name']}_seed0.npz").is_file()


def test_constraints_file_picks_the_modes_evaluated(tmp_path):
    f = tmp_path / "walk_trot.toml"
    f.write_text(WALK_TROT)
    out = tmp_path / "run"
    assert main(["evaluate", "--constraints", str(f), "--seconds", "3.5", "--seeds", "1", "--no-video",
                 "--quiet", "--out", str(out)]) == 0
    scores = json.loads((out / "scores.json").read_text())
    assert sorted(m["name"] for m in scores["modes"]) == ["trot", "walk"]
    assert sorted(p.name for p in (out / "recordings").iterdir()) == ["trot_seed0.npz", "walk_seed0.npz"]
    man = json.loads((out / "manifest.json").read_text())
    assert [m["name"] for m in man["config"]["modes"]] == ["walk", "trot"]
    # the API takes the same file, and names or matrices
    assert [m.name for m in cpg_mj.make_config(modes=str(f)).modes] == ["walk", "trot"]
    assert [m.name for m in cpg_mj.make_config(modes=["mode4", [1, 0, -1, 0, -1, 0, 1, 0]]).modes] == ["mode4", "trot"]


def test_a_constraints_file_that_admits_no_mode_is_one_line(tmp_path, capsys):
    f = tmp_path / "none.toml"
    f.write_text('[[constraint]]\nkind = "fixed"\ncpg = 1\nc = [1, 0]\n[[constraint]]\nkind = "fixed"\n'
                 'cpg = 1\nc = [0, 1]\n')
    assert main(["evaluate", "--constraints", str(f), "--no-video", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "admits no mode" in err[0]
    assert not (tmp_path / "run").exists()


def test_a_tiny_frequency_is_refused_at_once(tmp_path, capsys):
    t0 = time.perf_counter()
    code = main(["simulate", "--mode", "trot", "--frequency", "1e-300", "--seconds", "2",
                 "--out", str(tmp_path / "x.npz")])
    assert time.perf_counter() - t0 < 1.0
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "RK4 network steps" in err[0]
    with pytest.raises(ParameterError, match="RK4 network steps"):
        SimConfig(frequency_hz=1e-300)


# ----------------------------------------------------------------------- configuration
def test_set_config_file_and_flags_make_one_configuration(tmp_path):
    f = tmp_path / "cfg.toml"
    f.write_text('seconds = 6\n[cpg]\nA = 0.6\n[mapping]\nknee_lift = 0.5\n')
    settings = config.load_file(f)
    assert settings == {"seconds": 6, "cpg.A": 0.6, "mapping.knee_lift": 0.5}
    a = config.apply(None, settings)
    b = config.apply(None, config.parse_set(["seconds=6", "cpg.A=0.6", "mapping.knee_lift=0.5"]))
    c = cpg_mj.make_config(seconds=6, cpg={"A": 0.6}, mapping={"knee_lift": 0.5})
    assert a == b == c and config_hash(a) == config_hash(c)
    assert a.sim.cpg.A == 0.6 and a.sim.mapping.knee_lift == 0.5
    assert a.sim.mapping.hip_amplitude == cpg_mj.get_robot("quadruped").mapping.hip_amplitude
    assert config.apply(None, config.to_settings(a)) == a  # settings round-trip


def test_unknown_keys_get_a_suggestion():
    with pytest.raises(CpgMjError, match=r"did you mean 'mapping.knee_lift'"):
        config.parse_set(["mapping.kneelift=0.5"])
    with pytest.raises(CpgMjError, match="did you mean 'frequency_hz'"):
        cpg_mj.make_config(frequency=2.0)


def test_run_options_are_not_part_of_the_configuration():
    fields = {f.name for f in dataclasses.fields(EvalConfig)}
    assert not fields & {"video", "nthread", "out", "jobs", "progress"}
    d = config_dict(EvalConfig())
    assert "video" not in json.dumps(d) and "nthread" not in json.dumps(d)


def test_one_set_of_bounds_whichever_way_a_value_enters(tmp_path):
    bad = {"seconds": 1e9, "seeds": 100000, "frequency_hz": 1e-9, "settle_cycles": 1e12, "added_mass_kg": 1e300}
    for key, value in bad.items():
        with pytest.raises(CpgMjError, match=key.split("_")[0]):
            config.apply(None, {key: value})
        g = tmp_path / f"{key}.toml"
        g.write_text(f"[fixed]\n{key} = {value!r}\n[sweep]\ncpg.k = [1.0]\n")
        from cpg_mj.scale.sweep import GridError, load_grid
        with pytest.raises(GridError, match=key.split("_")[0]):
            load_grid(g)


def test_robot_spec_objects_are_accepted_as_robots():
    spec = dataclasses.replace(cpg_mj.get_robot("quadruped"), name="my-quadruped")
    cfg = SimConfig(robot=spec, seconds=1.5)
    assert cfg.robot_name == "my-quadruped"
    rec = cpg_mj.simulate(spec, "trot", seconds=1.5)[0]
    assert rec.robot == "my-quadruped" and rec.t.size == 150


# ----------------------------------------------------------------------- recording
def test_recording_saves_and_loads_bit_for_bit(tmp_path):
    rec = cpg_mj.simulate("quadruped", "walk", seeds=[3], seconds=1.2)[0]
    path = tmp_path / "r.npz"
    rec.save(path)
    back = Recording.load(path)
    assert sorted(back) == sorted(rec)
    for k in rec:
        a, b = np.asarray(rec[k]), np.asarray(back[k])
        assert a.dtype == b.dtype and a.shape == b.shape and (np.array_equal(a, b) or k == "failure_time"), k
    assert back.seed == 3 and back.schedule == rec.schedule and back.foot_contact.dtype == bool


def test_one_formula_for_torso_up_and_hip_angle():
    spec = cpg_mj.get_robot("quadruped")
    rec = cpg_mj.simulate(spec, "trot", seconds=1.2)[0]
    from cpg_mj.robots.spec import torso_up_from_quat

    assert np.array_equal(rec.torso_up, torso_up_from_quat(rec.torso_quat))
    assert np.array_equal(rec.hip_angle, spec.hip_angles_from_qpos(rec.qpos))


def test_json_convention_is_the_same_in_every_result_file(tmp_path):
    path = io.write_json(tmp_path / "x.json", {"cot": math.inf, "nan": math.nan, "neg": -math.inf, "v": (1.5,)})
    d = json.loads(path.read_text())
    assert d == {"cot": "inf", "nan": "nan", "neg": "-inf", "v": [1.5]}
    back = io.decode_non_finite(d)
    assert back["cot"] == math.inf and math.isnan(back["nan"]) and back["neg"] == -math.inf
    assert io.csv_text(["a", "b"], [{"a": math.inf, "b": None}]) == "a,b\ninf,\n"
