"""Videos on every core (cpg_mj.output.videos): worker processes write the same bytes as one job.

Short recordings (1 s, 21 frames per video) keep this fast; nothing is timed.
"""

import copy
import json

import numpy as np
import pytest

from cpg_mj.network.modes import NAMED_MODES
from cpg_mj.output import render, videos
from cpg_mj.robots.registry import get_robot
from cpg_mj.sim.config import SimConfig
from cpg_mj.sim.simulation import simulate
from cpg_mj.studies import report
from cpg_mj.util.errors import ParameterError

NAMES = ["walk", "trot", "bound"]


@pytest.fixture(scope="module")
def recs():
    return simulate(SimConfig(seconds=1.0), [NAMED_MODES[n] for n in NAMES], [0] * len(NAMES))


def jobs_for(recs, folder):
    folder.mkdir(parents=True, exist_ok=True)
    return [videos.VideoJob(get_robot("quadruped"), n, r["t"], r["qpos"], str(folder / f"{n}.mp4"), settle_s=0.5)
            for n, r in zip(NAMES, recs)]


@pytest.fixture(scope="module")
def both(recs, tmp_path_factory):
    d = tmp_path_factory.mktemp("videos")
    kept = copy.deepcopy(recs)
    one, stats1 = videos.make_videos(jobs_for(recs, d / "one"), jobs=1)
    two, stats2 = videos.make_videos(jobs_for(recs, d / "two"), jobs=2)
    return d, kept, (one, stats1), (two, stats2)


def test_two_jobs_write_the_same_bytes_as_one(both):
    d, _, (_, stats1), (_, stats2) = both
    assert stats1["jobs"] == 1 and stats2["jobs"] == 2
    for n in NAMES:
        a, b = (d / "one" / f"{n}.mp4").read_bytes(), (d / "two" / f"{n}.mp4").read_bytes()
        assert len(a) > 1000 and a[4:8] == b"ftyp"
        assert a == b, n
    # and the videos are of different runs, not one video three times
    assert len({(d / "one" / f"{n}.mp4").read_bytes() for n in NAMES}) == len(NAMES)


def test_contact_sheet_frames_are_the_same_from_workers(both, tmp_path):
    _, _, (one, _), (two, _) = both
    assert [r.name for r in one] == [r.name for r in two] == NAMES
    for a, b in zip(one, two):
        assert a.frames == b.frames == 21
        assert len(a.sheet) == len(b.sheet) == videos.SHEET_FRAMES
        for fa, fb in zip(a.sheet, b.sheet):
            assert fa.shape == (render.HEIGHT, render.WIDTH, 3) and fa.std() > 1
            assert np.array_equal(fa, fb)
    p1 = render.contact_sheet({r.name: r.sheet for r in one}, tmp_path / "one.png")
    p2 = render.contact_sheet({r.name: r.sheet for r in two}, tmp_path / "two.png")
    assert p1.read_bytes() == p2.read_bytes()


def test_workers_leave_the_recordings_untouched(both, recs):
    _, kept, _, _ = both
    for before, after in zip(kept, recs):
        for k, v in before.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(after[k], v, equal_nan=True), k


def test_cpu_use_is_measured_over_the_phase(both):
    _, _, (_, s1), (_, s2) = both
    for s in (s1, s2):
        assert s["videos"] == 3 and s["frames"] == 63
        assert s["wall_s"] > 0 and s["cpu_s"] > 0 and s["cores"] >= 1
        # children (workers, ffmpeg) are counted: some CPU, at most every core all the time (+ rounding)
        assert 0 < s["cores_busy"] <= 1.05
    assert s2["lp_num_threads"] == "1" or "LP_NUM_THREADS" in __import__("os").environ


def test_a_frame_depends_on_its_pose_only(recs):
    """MuJoCo places the floor near the previous update's camera; Camera.frame must not show it."""
    spec = get_robot("quadruped")
    q_far, q = recs[0]["qpos"][-1].copy(), recs[1]["qpos"][0]
    q_far[0] += 2.0  # the camera two metres away
    cam = render.Camera(spec.load_model(), spec.camera)
    try:
        fresh = cam.frame(q)
        cam.frame(q_far)
        after_far = cam.frame(q)
    finally:
        cam.close()
    assert np.array_equal(fresh, after_far)


def test_one_job_for_one_video_and_bad_jobs(recs, tmp_path):
    run = videos.VideoRun(jobs_for(recs[:1], tmp_path)[:1], jobs=8)
    assert run.jobs == 1  # never more workers than videos
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ParameterError, match="jobs must be an integer >= 1"):
            videos.VideoRun([], jobs=bad)


@pytest.mark.parametrize("field, value, needle", [
    ("robot", "", "robot must be"),
    ("robot", "quadruped", "robot must be a RobotSpec"),  # a worker is given the spec, never a name
    ("name", "", "name must be"),
    ("t", np.zeros((0,)), "t must be a non-empty"),
    ("qpos", np.zeros((5, 19)), "qpos must have shape"),
    ("width", 8, "width must be"),
    ("fps", float("nan"), "fps must be"),
])
def test_video_job_checks_its_fields(recs, tmp_path, field, value, needle):
    r = recs[0]
    kw = {"robot": get_robot("quadruped"), "name": "walk", "t": r["t"], "qpos": r["qpos"], "path": str(tmp_path / "x.mp4")}
    kw[field] = value
    with pytest.raises(ParameterError, match=needle):
        videos.VideoJob(**kw)


def test_time_line_names_every_phase():
    timing = {"simulate": 3.04, "metrics": 0.4, "plots": 2.0, "video": 20.0, "writing": 0.3, "total": 26.0}
    stats = {"videos": 8, "frames": 3208, "jobs": 2, "cores": 2, "cores_busy": 0.93}
    line = report.time_line(timing, stats)
    for needle in ("physics 3.0 s", "metrics 0.4 s", "plots 2.0 s", "video 20.0 s", "2 jobs", "93% of 2 cores",
                   "writing 0.3 s", "total 26.0 s"):
        assert needle in line, needle
    assert "\n" not in line
    json.dumps(stats)  # what the manifest records is plain JSON


def test_label_drawn_on_the_corner_equals_drawing_on_the_whole_frame():
    from PIL import Image, ImageDraw

    def whole_frame(img, text):  # the label as first written: Pillow on the full frame
        im = Image.fromarray(img)
        draw = ImageDraw.Draw(im)
        font = render._font(26)
        box = draw.textbbox((12, 10), text, font=font)
        draw.rectangle((box[0] - 6, box[1] - 4, box[2] + 6, box[3] + 4), fill=(0, 0, 0))
        draw.text((12, 10), text, fill=(255, 255, 255), font=font)
        return np.asarray(im)

    rng = np.random.default_rng(0)
    for i, text in enumerate(["walk   t =  0.00 s", "gallop   t = 19.95 s", "mode4 12.3s", "q0231 2.0s"]):
        img = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) if i % 2 else np.full((60, 80, 3), 90, np.uint8)
        kept = img.copy()
        out = render._label(img, text)
        assert np.array_equal(out, whole_frame(img, text)), text
        assert np.array_equal(img, kept)  # the input frame is not drawn on
        assert not np.array_equal(out, img)
