"""Schedules (Fig. 6) and phase measurement."""

import math
import random
import string

import numpy as np
import pytest

from cpg_mj.network import phase
from cpg_mj.network.params import CPGParams
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.studies.paper import FIG6_SCHEDULE, FIG6_STEPS, relock_report
from cpg_mj.util.errors import ScheduleError


def test_parse_fig6_schedule():
    s = parse_schedule("0:bound,1500:mode4,2000:trot")
    assert [(k, m.name) for k, m in s.entries] == [(0, "bound"), (1500, "mode4"), (2000, "trot")]
    assert s.mode_at(0).name == "bound" and s.mode_at(1499).name == "bound"
    assert s.mode_at(1500).name == "mode4" and s.mode_at(10**6).name == "trot"


def test_parse_literal_matrix_entries():
    s = parse_schedule("0:[1,0,-1,0,0,1,0,-1], 10 : [1,0,1,0,-1,0,-1,0]")
    assert [m.name for _, m in s.entries] == ["walk", "bound"]


@pytest.mark.parametrize(
    "text",
    ["", "bound", "1:bound", "0:bound,0:trot", "0:bound,10:trot,5:walk", "0:nope", "-1:bound",
     "0:bound,x:trot", "0:[1,0,-1,0", "0:bound]", "0:[1,0],5:walk", "0:bound,,5:trot", "٣:bound"],
)
def test_bad_schedules_are_refused(text):
    with pytest.raises(ScheduleError):
        parse_schedule(text)


def test_fuzz_schedule_parser_raises_only_schedule_errors():
    rng = random.Random(1234)
    alphabet = string.ascii_letters + string.digits + ",:[]-+ .qQ\t\n'\"" + "é٣"
    for _ in range(3000):
        text = "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 30)))
        try:
            s = parse_schedule(text)
        except ScheduleError:
            continue
        assert isinstance(s, Schedule) and s.entries[0][0] == 0


def test_upward_crossings_of_a_sine():
    dt = 0.01
    t = np.arange(0, 10, dt)
    c = phase.upward_crossings(np.sin(2 * math.pi * 0.5 * t - 0.3), dt)
    expect = (0.3 / (2 * math.pi) + np.arange(5)) / 0.5
    assert np.allclose(c, expect[: c.size], atol=1e-4)


def test_measure_known_lags_and_period():
    dt = 0.01
    t = np.arange(0, 20, dt)
    lags = np.array([0.0, 0.5, 0.75, 0.25])
    s = np.cos(2 * math.pi * (t[:, None] / 2.0 - lags))
    r = phase.measure(s, dt)
    assert np.allclose(r.lags, lags, atol=1e-3)
    assert np.allclose(r.periods, 2.0, atol=1e-3)
    assert np.allclose(r.amplitudes, 1.0, atol=1e-3)
    assert np.all(r.errors(lags) < 1e-3)


def test_circular_error_wraps():
    assert phase.circular_error(0.98, 0.02) == pytest.approx(0.04)
    assert phase.circular_error(0.5, 0.0) == pytest.approx(0.5)


def test_flat_signal_has_no_lag():
    r = phase.measure(np.zeros((100, 2)), 0.1)
    assert np.all(np.isnan(r.lags)) and np.all(np.isnan(r.periods))


def test_fig6_relocks_after_every_switch():
    rows = relock_report(CPGParams(), parse_schedule(FIG6_SCHEDULE), FIG6_STEPS)
    assert [r["mode"] for r in rows] == ["bound", "mode4", "trot"]
    for r in rows:
        assert r["relock_cycles"] < r["window_cycles"], r
        assert r["final_error_cycles"] <= 0.05


def test_relock_time_rules():
    t = np.arange(10.0)
    e = np.array([0.3, 0.2, 0.01, 0.2, 0.01, 0.01, 0.0, 0.01, 0.02, 0.01])
    assert phase.relock_time(t, e, 0.0, 10.0) == 4.0
    assert phase.relock_time(t, np.full(10, 0.3), 0.0, 10.0) == math.inf
    assert phase.relock_time(t, np.zeros(10), 2.0, 5.0) == 0.0
