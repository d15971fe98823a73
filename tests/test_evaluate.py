"""The main job: a short evaluation writes every promised file, and they hold what they claim."""

import csv
import json
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from cpg_mj.network.modes import PAPER_MODES
from cpg_mj.output.render import FPS, frame_indices
from cpg_mj.selection.evaluation import EvalConfig
from cpg_mj.selection.scoring import Weights, select
from cpg_mj.selection.terms import TERMS
from cpg_mj.sim.config import SimConfig
from cpg_mj.studies.evaluate import run_evaluation
from cpg_mj.studies.report import read_run

SECONDS = 3.0  # the shortest run evaluate accepts: the settle time (2 s) + 1 s
NAMES = [m.name for m in PAPER_MODES]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "run"
    res = subprocess.run(
        [sys.executable, "-m", "cpg_mj", "evaluate", "--seconds", str(SECONDS), "--seeds", "2", "--out", str(out)],
        capture_output=True, text=True, timeout=900,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    return out, res


def test_every_file_is_written(run_dir):
    out, _ = run_dir
    for f in ["scores.json", "scores.csv", "index.html", "manifest.json", "contact_sheet.png", "plots/scores.png"]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for name in NAMES:
        for f in [f"videos/{name}.mp4", f"plots/gait_{name}.png", f"plots/signals_{name}.png",
                  f"recordings/{name}_seed0.npz", f"recordings/{name}_seed1.npz"]:
            assert (out / f).is_file(), f
    assert not list(out.rglob("*.tmp*")), "temporary files left behind"


def test_scores_json_holds_the_contract(run_dir):
    out, res = run_dir
    s = json.loads((out / "scores.json").read_text())
    assert s["selected"] in NAMES
    assert set(s["pareto"]) <= set(NAMES)
    assert set(s["weights"]) == set(TERMS)
    assert {"mujoco", "numpy", "cpg_mj"} <= set(s["versions"])
    assert s["parameters"]["sim"]["seconds"] == SECONDS
    assert sorted(m["name"] for m in s["modes"]) == sorted(NAMES)
    keys = {"name", "c", "upright", "fell_at", "forward_speed_mps", "cost_of_transport", "work_j",
            "roll_rms_deg", "pitch_rms_deg", "phase_error_cycles", "duty_factor", "score", *TERMS}
    for m in s["modes"]:
        assert keys <= set(m), keys - set(m)
        assert 0.0 <= m["score"] <= 1.0
        for k in TERMS:
            assert 0.0 <= m[k] <= 1.0
        if not m["upright"]:
            assert m["score"] == 0.0 and m["fell_at"] is not None
    # the selected mode is the best total among the modes that stayed upright
    up = [m for m in s["modes"] if m["upright"]] or s["modes"]
    assert s["selected"] == max(up, key=lambda m: m["score"])["name"]
    assert "selected:" in res.stdout and "| rank | mode |" in res.stdout
    line = next(x for x in res.stdout.splitlines() if x.startswith("selected:"))
    tied = [m for m in s["tie"] if m != s["selected"]]
    assert ("tied with" in line) == (not s["decided"]) and all(m in line for m in tied), line  # a tie is a tie


def test_scores_csv_matches_json(run_dir):
    out, _ = run_dir
    s = json.loads((out / "scores.json").read_text())
    rows = list(csv.DictReader((out / "scores.csv").open()))
    assert [r["name"] for r in rows] == [m["name"] for m in s["modes"]]
    for r, m in zip(rows, s["modes"]):
        assert float(r["score"]) == pytest.approx(m["score"])


def test_recordings_are_the_simulate_format(run_dir):
    out, _ = run_dir
    d = np.load(out / "recordings" / "walk_seed0.npz")
    T = int(SECONDS * 100)
    assert d["t"].shape == (T,) and d["torso_pos"].shape == (T, 3) and d["hip_angle"].shape == (T, 4)
    assert d["foot_contact"].dtype == bool and d["power"].shape == (T,) and d["mass"].shape == ()


def test_manifest_marks_the_run_complete(run_dir, tmp_path):
    out, _ = run_dir
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and len(man["config_hash"]) == 64
    assert "scores.json" in man["files"] and man["seeds"] == [0, 1]
    assert read_run(out)["selected"] in NAMES
    (tmp_path / "scores.json").write_text("{}")
    from cpg_mj.util.errors import CpgMjError

    with pytest.raises(CpgMjError, match="did not complete"):
        read_run(tmp_path)


def test_video_decodes_with_expected_frames_not_blank(run_dir):
    out, _ = run_dir
    frames = list(iio.imiter(out / "videos" / "trot.mp4"))
    t = np.load(out / "recordings" / "trot_seed0.npz")["t"]
    assert len(frames) == frame_indices(t, FPS).size
    assert frames[0].shape == (480, 640, 3)
    for f in (frames[0], frames[len(frames) // 2], frames[-1]):
        assert f.std() > 10.0  # not a blank frame
    # the robot is in the picture: the middle of the frame differs from the sky at the top
    mid = frames[len(frames) // 2]
    assert abs(float(mid[200:400, 200:440].mean()) - float(mid[:40].mean())) > 5.0


def test_html_links_every_artifact(run_dir):
    out, _ = run_dir
    page = (out / "index.html").read_text()
    for name in NAMES:
        assert f"videos/{name}.mp4" in page and f"plots/gait_{name}.png" in page
    assert "contact_sheet.png" in page and "Selected:" in page


def test_selection_follows_the_weights():
    res = run_evaluation(EvalConfig(sim=SimConfig(seconds=4.0), seeds=1), progress=False)
    upright = [s for s in res.summaries if s.upright]
    assert len(upright) >= 2
    fastest = max(upright, key=lambda s: s.mean["forward_speed_mps"]).mode
    cheapest = max(upright, key=lambda s: s.score_mean["energy"]).mode
    steadiest = max(upright, key=lambda s: s.score_mean["stability"]).mode
    assert select(res.summaries, Weights(stability=0, energy=0, speed=1, gait=0)).mode == fastest
    assert select(res.summaries, Weights(stability=0, energy=1, speed=0, gait=0)).mode == cheapest
    assert select(res.summaries, Weights(stability=1, energy=0, speed=0, gait=0)).mode == steadiest


@pytest.mark.parametrize(
    "args",
    [["--robot", "nope"], ["--seconds", "0"], ["--seconds", "2"], ["--seeds", "0"], ["--weights", "/nope.toml"],
     ["--frequency", "-1"]],
)
def test_evaluate_bad_input(tmp_path, args, forked_cli):
    out = tmp_path / "run"
    # a process per case, forked from one that imported cpg_mj (the fixture above runs a fresh one)
    res = forked_cli.run("evaluate", *args, "--no-video", "--out", str(out), timeout=300)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (out / "manifest.json").exists() and not (out / "scores.json").exists()


def test_bad_weights_file(tmp_path, forked_cli):
    w = tmp_path / "w.toml"
    w.write_text("speed = -1\n")
    res = forked_cli.run("evaluate", "--weights", str(w), "--no-video", "--out", str(tmp_path / "run"), timeout=300)
    assert res.returncode == 2 and "speed" in res.stderr
    assert not (tmp_path / "run" / "scores.json").exists()
