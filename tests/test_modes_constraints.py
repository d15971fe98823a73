"""Tables 1-3: named modes, the four constraints, enumeration, constraints files."""

import itertools
import textwrap

import numpy as np
import pytest

from cpg_mj.network.constraints import (
    CONSTRAINT_1,
    CONSTRAINT_2,
    CONSTRAINT_3,
    CONSTRAINT_4,
    PAPER_CONSTRAINTS,
    PAPER_CONSTRAINTS_FILE,
    AllOf,
    DistinctTargets,
    Fixed,
    Linear,
    SingleTarget,
    SumZero,
    all_matrices,
    enumerate_modes,
    load_constraints,
)
from cpg_mj.network.modes import NAMED_MODES, PAPER_MODES, TABLE1, TABLE3, TransitionMatrix, parse_mode
from cpg_mj.util.errors import ConstraintError, ModeError

# Tables 1 and 3, typed in from the paper in its flat order.
PAPER_TABLES = {
    "walk": [1, 0, -1, 0, 0, 1, 0, -1],
    "trot": [1, 0, -1, 0, -1, 0, 1, 0],
    "bound": [1, 0, 1, 0, -1, 0, -1, 0],
    "gallop": [1, 0, 0, -1, 0, 1, -1, 0],
    "mode1": [1, 0, -1, 0, 0, -1, 0, 1],
    "mode2": [1, 0, 0, -1, -1, 0, 0, 1],
    "mode3": [1, 0, 0, 1, -1, 0, 0, -1],
    "mode4": [1, 0, 0, 1, 0, -1, -1, 0],
}


def test_named_modes_match_the_paper_tables():
    assert {k: list(v.flat) for k, v in NAMED_MODES.items()} == PAPER_TABLES
    assert list(TABLE1) == ["walk", "trot", "bound", "gallop"]
    assert list(TABLE3) == ["mode1", "mode2", "mode3", "mode4"]


def test_walk_phases_match_section_2_3():
    # RF lags LF by pi, LH by 3pi/2, RH by pi/2 (steps 6-8 of the design procedure).
    assert np.allclose(NAMED_MODES["walk"].intended_lags, [0, 0.5, 0.75, 0.25])
    assert np.allclose(NAMED_MODES["trot"].intended_lags, [0, 0.5, 0.5, 0])


def test_enumeration_gives_exactly_tables_1_and_3():
    modes = enumerate_modes(4, PAPER_CONSTRAINTS)
    assert [m.name for m in modes] == list(PAPER_TABLES)
    assert {tuple(m.flat) for m in modes} == {tuple(v) for v in PAPER_TABLES.values()}


def _brute_force(n, pred):
    return {flat for flat in itertools.product((-1, 0, 1), repeat=2 * n) if pred(flat)}


def _paper_pred(f):
    c = [(f[2 * i], f[2 * i + 1]) for i in range(4)]
    return (
        c[0] == (1, 0)
        and sum(r[0] for r in c) == 0
        and sum(r[1] for r in c) == 0
        and all(abs(r[0] + r[1]) == 1 for r in c[1:])
        and c[1] != c[3]
        and c[2][0] != 1
    )  # written out in full: this one restates Table 2 independently of the helpers below


def test_vectorized_enumeration_matches_brute_force_loop():
    got = {m.flat for m in enumerate_modes(4, PAPER_CONSTRAINTS)}
    assert got == _brute_force(4, _paper_pred)


def test_each_constraint_removes_modes():
    counts = []
    for k in range(5):
        counts.append(len(enumerate_modes(4, PAPER_CONSTRAINTS[:k])))
    assert counts[0] == 3**8
    assert counts == sorted(counts, reverse=True) and len(set(counts)) == 5
    assert counts[-1] == 8


def test_all_matrices_is_complete_and_unique():
    C = all_matrices(3)
    assert C.shape == (729, 3, 2)
    assert len({tuple(r.ravel()) for r in C}) == 729


def test_paper_constraints_file_equals_builtin():
    n, cons = load_constraints(PAPER_CONSTRAINTS_FILE)
    assert n == 4
    assert [m.flat for m in enumerate_modes(n, cons)] == [m.flat for m in enumerate_modes(4, PAPER_CONSTRAINTS)]


# Constraints 1-3 of the paper, for any n, as file text and as a plain-Python predicate.
BASE_TOML = """
[[constraint]]
kind = "fixed"
cpg = 1
c = [1, 0]
[[constraint]]
kind = "sum_zero"
[[constraint]]
kind = "single_target"
"""


def _rows(fl):
    return [(fl[2 * i], fl[2 * i + 1]) for i in range(len(fl) // 2)]


def _base_pred(c):
    return (c[0] == (1, 0) and sum(r[0] for r in c) == 0 and sum(r[1] for r in c) == 0
            and all(abs(r[0] + r[1]) == 1 for r in c[1:]))


def test_custom_constraints_file(tmp_path):
    # Only the modes whose hind legs are in anti-phase with each other: trot, bound, ...
    f = tmp_path / "mine.toml"
    f.write_text("n = 4\n" + BASE_TOML + textwrap.dedent("""
        [[constraint]]
        name = "hind legs in antiphase"
        kind = "linear"
        expr = "c31 + c41 == 0"
        [[constraint]]
        kind = "linear"
        expr = "c32 + c42 == 0"
    """))
    n, cons = load_constraints(f)
    got = {m.flat for m in enumerate_modes(n, cons)}

    def pred(fl):
        c = _rows(fl)
        return _base_pred(c) and c[2][0] + c[3][0] == 0 and c[2][1] + c[3][1] == 0

    assert got == _brute_force(4, pred)
    assert len(got) > 0


def test_n6_enumeration_matches_brute_force(tmp_path):
    f = tmp_path / "hexapod.toml"
    f.write_text("n = 6\n" + BASE_TOML + textwrap.dedent("""
        [[constraint]]
        kind = "distinct_targets"
        pairs = [[1, 2], [3, 4], [5, 6]]
    """))
    n, cons = load_constraints(f)
    modes = enumerate_modes(n, cons)

    def pred(fl):
        c = _rows(fl)
        return _base_pred(c) and c[0] != c[1] and c[2] != c[3] and c[4] != c[5]

    assert {m.flat for m in modes} == _brute_force(6, pred)
    assert all(m.n == 6 and m.name.startswith("q") for m in modes)


def test_constraints_compose_and_apply_to_single_matrices():
    walk = NAMED_MODES["walk"]
    c = CONSTRAINT_1 & CONSTRAINT_2
    assert isinstance(c, AllOf) and c(walk)
    bad = TransitionMatrix(((1, 0), (1, 0), (1, 0), (-1, 0)))
    assert not CONSTRAINT_2(bad)
    assert not CONSTRAINT_4(TransitionMatrix(((1, 0), (-1, 0), (1, 0), (-1, 0))))  # c31 = 1
    assert not CONSTRAINT_4(TransitionMatrix(((1, 0), (0, 1), (-1, 0), (0, 1))))  # X2 = X4
    assert SingleTarget((2,))(walk) and not SingleTarget((2,))(TransitionMatrix(((1, 0), (1, 1))))


def test_linear_expressions():
    C = all_matrices(2)
    m = Linear("c11 - 2*c22 >= 1").mask(C)
    assert np.array_equal(m, C[:, 0, 0] - 2 * C[:, 1, 1] >= 1)
    assert np.array_equal(Linear("c12 not in [0, 1]").mask(C), C[:, 0, 1] == -1)


@pytest.mark.parametrize("expr", ["c31 ! 1", "x > 1", "c11 in 3", "c11 == a", "c11 c12 == 1", "== 1"])
def test_bad_linear_expression(expr):
    with pytest.raises(ConstraintError):
        Linear(expr)


@pytest.mark.parametrize(
    "body,match",
    [
        ("n = 4\n[[constraint]]\nkind = 'nope'\n", "unknown kind"),
        ("n = 4\n[[constraint]]\nkind = 'fixed'\ncpg = 1\n", "needs c"),
        ("n = 4\n[[constraint]]\nkind = 'fixed'\ncpg = 9\nc = [1, 0]\n", "CPG 9 does not exist"),
        ("n = 4\n[[constraint]]\nkind = 'fixed'\ncpg = 1\nc = [2, 0]\n", "c must be"),
        ("n = 4\n[[constraint]]\nkind = 'linear'\nexpr = 'c11 ~ 1'\n", "no comparison"),
        ("n = 4\n[[constraint]]\nkind = 'linear'\nexpr = 'c11 == 1'\ncolour = 1\n", "unknown field"),
        ("n = 0\n", "n must be"),
        ("n = 99\n", "n must be"),
        ("m = 4\n", "unknown top-level"),
        ("n = [\n", "not valid TOML"),
    ],
)
def test_bad_constraints_file(tmp_path, body, match):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(ConstraintError, match=match) as e:
        load_constraints(f)
    assert "bad.toml" in str(e.value)


def test_missing_constraints_file(tmp_path):
    with pytest.raises(ConstraintError, match="not found"):
        load_constraints(tmp_path / "none.toml")


def test_parse_mode_names_literals_and_errors():
    assert parse_mode("walk") is NAMED_MODES["walk"]
    assert parse_mode("[1,0,-1,0,0,1,0,-1]").name == "walk"
    assert parse_mode("[1,0,1,0,1,0,1,0]").name == "q0000"
    assert parse_mode("q0220").name == "trot"
    for bad in ["wlak", "[1,0,2,0]", "[1,0,-1]", "[]", "[1,0", "[1.5,0]", "[True,0]", "", "q01x"]:
        with pytest.raises(ModeError):
            parse_mode(bad)


def test_generated_names_round_trip():
    for m in enumerate_modes(4, PAPER_CONSTRAINTS[:3]):
        assert parse_mode(m.name).flat == m.flat
    assert [m.name for m in PAPER_MODES] == list(PAPER_TABLES)


def test_transition_matrix_validation():
    with pytest.raises(ModeError):
        TransitionMatrix(((1, 0, 0),))
    with pytest.raises(ModeError):
        TransitionMatrix(((1, 2),))
    with pytest.raises(ModeError):
        TransitionMatrix.from_flat([1, 0, 1])


def test_constraint_objects_validate():
    with pytest.raises(ConstraintError):
        Fixed(0, (1, 0))
    with pytest.raises(ConstraintError):
        SumZero((3,))
    with pytest.raises(ConstraintError):
        DistinctTargets(())
    with pytest.raises(ConstraintError, match="too large"):
        all_matrices(9)
    assert CONSTRAINT_3.name == "constraint 3"
