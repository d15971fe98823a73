"""The slip measure measures slip: a rolling ball has none, a sliding block slides at its
speed, and on our robot less friction means more slip."""

import types

import mujoco
import numpy as np
import pytest

from cpg_mj.metrics.slip import foot_slip_speeds, slip_ratio

BALL = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" friction="{mu} 0.005 0.0001"/>
    <body name="foot" pos="0 0 {z}">
      <freejoint/>
      <geom name="g" type="{kind}" size="{size}" mass="1" friction="{mu} 0.005 0.0001"/>
      <site name="s" type="sphere" size="{site}"/>
    </body>
  </worldbody>
  <sensor><touch name="t" site="s"/></sensor>
</mujoco>
"""


def run(kind, size, z, site, mu, qvel, seconds=1.0):
    m = mujoco.MjModel.from_xml_string(BALL.format(kind=kind, size=size, z=z, site=site, mu=mu))
    d = mujoco.MjData(m)
    d.qvel[:] = qvel
    qpos, contact, pos = [], [], []
    for _ in range(int(seconds / 0.01)):
        mujoco.mj_step(m, d, 5)
        qpos.append(d.qpos.copy())
        contact.append([d.sensordata[0]] * 4)
        pos.append(d.qpos[:3].copy())
    robot = types.SimpleNamespace(foot_sensors=("t",) * 4)
    s = foot_slip_speeds(m, robot, np.array(qpos), np.array(contact), 0.01)
    return s, np.array(pos)


def test_a_rolling_ball_does_not_slip():
    r, v = 0.05, 0.5
    s, pos = run("sphere", r, r, 1.5 * r, 1.0, [v, 0, 0, 0, v / r, 0])
    speed = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1).mean() / 0.01
    assert speed > 0.3  # it really moves
    assert np.nanmean(s) < 0.02 * speed
    assert slip_ratio(s, pos, 0.01) < 0.02


def test_a_ball_that_slides_without_rolling_slips():
    r, v = 0.05, 0.5
    s, pos = run("sphere", r, r, 1.5 * r, 0.0, [v, 0, 0, 0, 0, 0], seconds=0.5)
    assert np.nanmean(s) == pytest.approx(v, rel=0.02)
    assert slip_ratio(s, pos, 0.01) == pytest.approx(1.0, rel=0.02)


def test_a_sliding_block_slips_at_its_speed():
    s, pos = run("box", "0.05 0.05 0.05", 0.05, 0.1, 0.0, [0.4, 0, 0, 0, 0, 0], seconds=0.5)
    assert np.nanmean(s) == pytest.approx(0.4, rel=0.02)


def test_no_contact_is_no_slip_sample():
    s, pos = run("sphere", 0.05, 1.0, 0.075, 1.0, [0.3, 0, 0, 0, 0, 0], seconds=0.2)  # falling, never lands
    assert np.all(np.isnan(s)) and np.isnan(slip_ratio(s, pos, 0.01))


def test_every_scores_row_has_the_slip_ratio_and_heavy_slip_is_said(tmp_path, capsys):
    from cpg_mj.cli import main

    rc = main(["evaluate", "--seconds", "4", "--seeds", "1", "--set", "modes=[\"trot\", \"gallop\"]", "--no-video", "--quiet",
               "--out", str(tmp_path / "r")])
    assert rc == 0
    import json

    rows = json.loads((tmp_path / "r" / "scores.json").read_text())["modes"]
    assert all(0 <= r["slip_ratio"] < 5 for r in rows)
    err = capsys.readouterr().err
    heavy = [r["name"] for r in rows if r["slip_ratio"] > 0.3]
    said = [x for x in err.splitlines() if x.startswith("cpg-mj: warning: the feet slide")]
    assert len(said) == (1 if heavy else 0)
    assert all(n in said[0] for n in heavy)
