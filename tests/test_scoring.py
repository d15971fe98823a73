"""Tests of cpg_mj.selection.scoring: bounded terms, weighted totals, aggregation, selection."""

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cpg_mj.metrics.measures import Metrics
from cpg_mj.selection import scoring as S
from cpg_mj.selection import terms as T
from cpg_mj.util.errors import ParameterError

BASE = Metrics(
    upright=True, fell_at=None, fall_reason="",
    min_torso_up=1.0, mean_torso_up=1.0, roll_rms_deg=0.0, pitch_rms_deg=0.0,
    height_std_m=0.005, height_range_m=0.02, work_j=300.0, cot=1.0, mean_power_w=30.0,
    forward_distance_m=2.5, forward_speed_mps=0.25, lateral_drift_m=0.0,
    heading_change_deg=0.0, froude=0.02, advancing=True,
    phase_lags=(0.0, 0.5, 0.75, 0.25), phase_errors=(0.0, 0.0, 0.0, 0.0),
    phase_error_cycles=0.0, gait_period_s=0.5, gait_cycles=20, footfall_error_cycles=0.0,
    duty_factor=(0.7, 0.7, 0.7, 0.7), duty_factor_mean=0.7, settle_s=2.0, duration_s=10.0,
)  # fmt: skip


def mk(**kw) -> Metrics:
    return dataclasses.replace(BASE, **kw)


def fallen(m: Metrics, at: float = 3.0) -> Metrics:
    return dataclasses.replace(m, upright=False, fell_at=at, fall_reason="torso_up 0.5 < 0.7")


# ---------------------------------------------------------------------------- terms


def test_term_values_by_hand():
    assert T.energy_term(0.0) == 1.0
    assert T.energy_term(T.COT_REF) == pytest.approx(0.5)
    assert T.energy_term(3.0) == pytest.approx(1 / (1 + 3.0 / T.COT_REF))
    assert T.energy_term(math.inf) == 0.0 and T.energy_term(math.nan) == 0.0
    assert T.speed_term(T.SPEED_REF_MPS) == pytest.approx(0.5)
    assert T.speed_term(4 * T.SPEED_REF_MPS) == pytest.approx(0.8)
    assert T.speed_term(0.0) == 0.0 and T.speed_term(-0.3) == 0.0
    assert T.speed_term(0.3, advancing=False) == 0.0
    assert T.gait_term(0.0) == 1.0
    assert T.gait_term(0.125) == pytest.approx(0.5)
    assert T.gait_term(0.25) == 0.0 and T.gait_term(0.5) == 0.0 and T.gait_term(math.nan) == 0.0


def test_stability_term_by_hand():
    assert T.stability_term(0.0, 0.0, 1.0) == 1.0
    assert T.stability_term(1.2, 1.6, 1.0) == 1.0  # tilt 2 deg: inside the free band
    # tilt hypot(12, 16) = 20 deg = free band + margin -> value at margin
    assert T.stability_term(12.0, 16.0, 1.0) == pytest.approx(T.TILT_VALUE_AT_MARGIN)
    assert T.stability_term(0.0, 0.0, 0.85) == pytest.approx(0.5)  # half way to 0.7
    assert T.stability_term(0.0, 0.0, 0.7) == 0.0
    assert T.stability_term(12.0, 16.0, 0.85) == pytest.approx(0.5 * T.TILT_VALUE_AT_MARGIN)
    assert T.stability_term(math.nan, 0.0, 1.0) == 0.0
    assert T.stability_term(5.0, 0.0, 1.0) > T.stability_term(8.0, 0.0, 1.0)


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)
metrics_st = st.builds(
    mk,
    upright=st.booleans(),
    advancing=st.booleans(),
    roll_rms_deg=finite_or_not,
    pitch_rms_deg=finite_or_not,
    min_torso_up=finite_or_not,
    cot=finite_or_not,
    forward_speed_mps=finite_or_not,
    phase_error_cycles=finite_or_not,
)
weights_st = (
    st.tuples(*[st.floats(0.0, 100.0) for _ in T.TERMS])
    .filter(lambda ws: sum(ws) > 0)
    .map(lambda ws: S.Weights(**dict(zip(T.TERMS, ws))))
)


@settings(max_examples=300, deadline=None)
@given(metrics_st, weights_st)
def test_terms_bounded_and_total_is_weighted_mean(m, w):
    s = S.score(m, w)
    assert list(s.terms) == list(T.TERMS)
    for k, v in s.terms.items():
        assert 0.0 <= v <= 1.0, k
    assert 0.0 <= s.total <= 1.0 + 1e-12
    if m.upright:
        expected = sum(getattr(w, k) * s.terms[k] for k in T.TERMS) / sum(
            getattr(w, k) for k in T.TERMS
        )
        assert s.total == pytest.approx(expected, abs=1e-12)
    else:
        assert s.total == 0.0


def test_total_by_hand_with_default_weights():
    m = mk(roll_rms_deg=0.0, cot=1.0, forward_speed_mps=0.25, footfall_error_cycles=0.125)
    s = S.score(m)
    assert s.terms == pytest.approx({"stability": 1.0, "energy": 0.5, "speed": 0.5, "gait": 0.5})
    assert s.total == pytest.approx(0.25 * 1.0 + 0.35 * 0.5 + 0.25 * 0.5 + 0.15 * 0.5)


def test_the_gait_term_scores_the_feet_not_the_hips():
    trotting_feet = mk(phase_error_cycles=0.0, footfall_error_cycles=0.33)  # hips on walk phases, feet trot
    assert S.score(trotting_feet).terms["gait"] == 0.0
    assert S.score(mk(phase_error_cycles=0.3, footfall_error_cycles=0.0)).terms["gait"] == 1.0


def test_fallen_run_scores_zero_but_keeps_terms():
    up = S.score(BASE)
    down = S.score(fallen(BASE))
    assert up.total > 0 and down.total == 0.0
    assert down.terms == up.terms and not down.upright
    json.dumps(down.to_dict(), allow_nan=False)


# ---------------------------------------------------------------------------- weights


def test_weights_validation_names_the_field():
    with pytest.raises(ParameterError, match="Weights.energy"):
        S.Weights(energy=-1.0)
    with pytest.raises(ParameterError, match="Weights.speed"):
        S.Weights(speed=math.nan)
    with pytest.raises(ParameterError, match="Weights.gait"):
        S.Weights(gait="0.1")
    with pytest.raises(ParameterError, match="all weights are zero"):
        S.Weights(0, 0, 0, 0)


def test_default_file_equals_dataclass_defaults():
    assert S.load_weights(T.DEFAULT_WEIGHTS_PATH) == S.Weights()


def test_partial_file_keeps_defaults(tmp_path):
    p = tmp_path / "w.toml"
    p.write_text("speed = 2\nenergy = 0\n")
    w = S.load_weights(p)
    assert w == S.Weights(speed=2.0, energy=0.0)


@pytest.mark.parametrize(
    "text, key",
    [
        ("spede = 1.0\n", "spede"),
        ('energy = "high"\n', "energy"),
        ("energy = true\n", "energy"),
        ("stability = -0.5\n", "stability"),
        ("gait = nan\n", "gait"),
        ("[energy]\nvalue = 1\n", "energy"),
    ],
)
def test_weights_file_errors_name_file_and_key(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ParameterError) as exc:
        S.load_weights(p)
    msg = str(exc.value)
    assert "bad.toml" in msg and repr(key) in msg and "\n" not in msg


def test_weights_file_all_zero_invalid_and_missing(tmp_path):
    p = tmp_path / "zero.toml"
    p.write_text("stability = 0\nenergy = 0\nspeed = 0\ngait = 0.0\n")
    with pytest.raises(ParameterError, match="zero.toml.*all weights are zero"):
        S.load_weights(p)
    p = tmp_path / "broken.toml"
    p.write_text("energy = \n")
    with pytest.raises(ParameterError, match="broken.toml.*invalid TOML"):
        S.load_weights(p)
    with pytest.raises(ParameterError, match="nope.toml"):
        S.load_weights(tmp_path / "nope.toml")


# ---------------------------------------------------------------------------- aggregation


def test_aggregate_means_spread_upright_and_fell_at():
    a1 = mk(forward_speed_mps=0.2, duty_factor=(0.6, 0.6, 0.6, 0.6))
    a2 = mk(forward_speed_mps=0.4, duty_factor=(0.8, 0.6, 0.6, 0.6))
    b = [fallen(mk(), at=5.0), mk(), fallen(mk(), at=3.0)]
    rows = S.aggregate({"walk": [a1, a2], "trot": b})
    assert [r.mode for r in rows] == ["walk", "trot"]
    walk, trot = rows
    assert walk.n_seeds == 2 and walk.upright and walk.fell_at is None
    assert walk.mean["forward_speed_mps"] == pytest.approx(0.3)
    assert walk.std["forward_speed_mps"] == pytest.approx(0.1)
    assert walk.mean["duty_factor"] == pytest.approx((0.7, 0.6, 0.6, 0.6))
    assert walk.std["duty_factor"][0] == pytest.approx(0.1)
    t1, t2 = S.score(a1).total, S.score(a2).total
    assert walk.score_mean["total"] == pytest.approx((t1 + t2) / 2)
    assert walk.score_std["total"] == pytest.approx(abs(t1 - t2) / 2)
    assert not trot.upright and trot.n_upright == 1 and trot.fell_at == 3.0
    assert trot.score_mean["total"] == pytest.approx(S.score(mk()).total / 3)
    assert len(trot.fall_reasons) == 2
    json.dumps(trot.to_dict(), allow_nan=False)


def test_aggregate_from_pairs_and_inf_cot():
    rows = S.aggregate([("bound", mk(cot=math.inf)), ("bound", mk(cot=1.0))])
    (r,) = rows
    assert r.mean["cot"] == math.inf and math.isnan(r.std["cot"])
    assert json.loads(json.dumps(r.to_dict(), allow_nan=False))["mean"]["cot"] == "inf"


# ---------------------------------------------------------------------------- Pareto front


def test_pareto_front_hand_built():
    rows = S.aggregate(
        {
            "A": [mk(forward_speed_mps=0.5, cot=2.0, roll_rms_deg=0.0)],  # fastest
            "B": [mk(forward_speed_mps=0.3, cot=0.5, roll_rms_deg=10.0)],  # cheapest
            "C": [mk(forward_speed_mps=0.3, cot=0.6, roll_rms_deg=10.0)],  # B but dearer
            "D": [mk(forward_speed_mps=0.2, cot=3.0, roll_rms_deg=15.0)],  # worse than A
            "E": [fallen(mk(forward_speed_mps=9.0, cot=0.01, roll_rms_deg=0.0))],
            "F": [mk(forward_speed_mps=0.3, cot=0.5, roll_rms_deg=10.0)],  # equal to B
            "G": [mk(forward_speed_mps=0.1, cot=4.0, roll_rms_deg=0.0)],  # A beats it, ties stab
        }
    )
    assert S.pareto_front(rows) == ("A", "B", "F")


def test_pareto_keeps_a_trade_off():
    rows = S.aggregate(
        {
            "fast": [mk(forward_speed_mps=0.5, cot=3.0)],
            "cheap": [mk(forward_speed_mps=0.1, cot=0.3)],
            "steady": [mk(forward_speed_mps=0.1, cot=3.0, roll_rms_deg=0.0)],
        }
    )
    rows_wobbly = S.aggregate(
        {
            "fast": [mk(forward_speed_mps=0.5, cot=3.0, roll_rms_deg=8.0)],
            "cheap": [mk(forward_speed_mps=0.1, cot=0.3, roll_rms_deg=8.0)],
            "steady": [mk(forward_speed_mps=0.1, cot=3.0, roll_rms_deg=0.0)],
        }
    )
    assert S.pareto_front(rows) == ("fast", "cheap")  # steady only ties on stability
    assert S.pareto_front(rows_wobbly) == ("fast", "cheap", "steady")


# ---------------------------------------------------------------------------- selection

FAST = mk(forward_speed_mps=0.5, forward_distance_m=5.0, cot=3.0)  # speed .667, energy .25
SLOW = mk(forward_speed_mps=0.1, forward_distance_m=1.0, cot=0.3)  # speed .286, energy .769


def test_weights_steer_the_selection():
    rows = S.aggregate({"fast": [FAST, FAST], "cheap": [SLOW, SLOW]})
    by_speed = S.select(rows, S.Weights(stability=0, energy=0, speed=1, gait=0))
    by_energy = S.select(rows, S.Weights(stability=0, energy=1, speed=0, gait=0))
    assert by_speed.mode == "fast" and by_speed.runner_up == "cheap"
    assert by_energy.mode == "cheap" and by_energy.runner_up == "fast"
    assert by_speed.margin == pytest.approx(0.5 / 0.75 - 0.1 / 0.35)
    assert by_energy.margin == pytest.approx(1 / 1.3 - 1 / 4.0)
    assert "speed" in by_speed.why and "cheap" in by_speed.why
    assert "energy" in by_energy.why and "fast" in by_energy.why
    # defaults: 0.35 * 0.769 + 0.25 * 0.286 (cheap) > 0.35 * 0.25 + 0.25 * 0.667 (fast)
    d = S.select(rows)
    assert d.mode == "cheap"
    assert "driven by energy" in d.why and "better on speed" in d.why


def test_select_tie_break_by_paper_mode_order():
    rows = S.aggregate({"trot": [BASE], "walk": [BASE], "zz": [BASE], "aa": [BASE]})
    sel = S.select(rows)
    assert sel.mode == "walk" and sel.margin == 0.0 and "tied" in sel.why
    assert [m for m, _ in sel.ranking] == ["walk", "trot", "zz", "aa"]


def test_select_prefers_modes_that_never_fall():
    great, okay = mk(cot=0.1, forward_speed_mps=1.0), mk(cot=2.0, forward_speed_mps=0.1)
    rows = S.aggregate({"walk": [great, great, fallen(great)], "trot": [okay, okay, okay]})
    assert rows[0].score_mean["total"] > rows[1].score_mean["total"]
    sel = S.select(rows)
    assert sel.mode == "trot" and sel.upright and "fell" in sel.why
    all_fell = S.aggregate({"walk": [fallen(great)], "trot": [fallen(okay)]})
    sel = S.select(all_fell)
    assert sel.mode == "walk" and not sel.upright and "no mode stayed upright" in sel.why


def test_select_errors_and_single_mode():
    with pytest.raises(ParameterError, match="no modes"):
        S.select([])
    sel = S.select(S.aggregate({"gallop": [BASE]}))
    assert sel.mode == "gallop" and sel.runner_up is None and "only mode" in sel.why


def test_a_tie_is_reported_as_a_tie_and_a_clear_lead_is_not():
    from cpg_mj.metrics.confidence import decide, seeds_to_separate, t_interval

    def summ(mode, totals):
        runs = [mk(cot=1.0, forward_speed_mps=0.3) for _ in totals]
        s = S.summarize(mode, runs)
        scores = tuple(dataclasses.replace(sc, total=t) for sc, t in zip(s.scores, totals))
        return dataclasses.replace(s, scores=scores)

    a = summ("trot", [0.675, 0.676, 0.674])
    b = summ("mode2", [0.676, 0.673, 0.675])   # mean 0.001 behind, spread larger than that
    c = summ("walk", [0.60, 0.61, 0.59])
    d = decide([a, b, c], ["trot", "mode2", "walk"])
    assert not d.decided and d.tie == ("trot", "mode2")
    assert "TIE" in d.text()
    assert decide([a, c], ["trot", "walk"]).decided
    # one seed: nothing can be told apart
    assert t_interval([0.5])[1] == float("inf")
    assert not decide([summ("trot", [0.7]), summ("walk", [0.6])], ["trot", "walk"]).decided
    # the seeds needed grow as the spread grows
    assert seeds_to_separate(0.001, 0.001) < seeds_to_separate(0.001, 0.003)
    m, hw = t_interval([1.0, 2.0, 3.0])
    assert m == 2.0 and abs(hw - 4.302652729911275 * 1.0 / 3 ** 0.5) < 1e-9
