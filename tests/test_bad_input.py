"""Bad input everywhere a user types: every CLI flag, every field of the input files.

Each case runs ``cpg_mj.cli.main([...])`` in-process, in its own empty folder with one bad
value, and expects exit status 2, exactly one stderr line ``cpg-mj: error: ...`` that
names what is wrong, no traceback, no warning, and no file or folder left behind. Runs
are tiny (``--seconds 3``), and the bad values are refused before any simulation. A few
cases also run as real ``python -m cpg_mj`` processes (the process path: exit status,
stderr), see ``test_bad_input_in_a_real_process``.

Then fuzz tests: the parsers a user's text reaches raise only their documented
``CpgMjError`` subclass (and a single-line message), never anything else.
"""

import contextlib
import dataclasses
import io as _io
import os
import random
import string
import subprocess
import sys
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest

from cpg_mj.cli import build_parser, main
from cpg_mj.network.constraints import Linear, all_matrices, load_constraints
from cpg_mj.network.modes import TransitionMatrix, parse_mode
from cpg_mj.network.schedule import Schedule, parse_schedule
from cpg_mj.selection.scoring import Weights, load_weights
from cpg_mj.util.errors import ConstraintError, CpgMjError, ModeError, ParameterError, ScheduleError

SIG = ["signals", "--schedule", "0:bound", "--steps", "10", "--out", "{dir}/out.npz"]
SIM = ["simulate", "--mode", "trot", "--seconds", "3", "--out", "{dir}/out.npz"]
EV = ["evaluate", "--seconds", "3", "--seeds", "1", "--no-video", "--quiet", "--out", "{dir}/run"]
PAP = ["paper", "--out", "{dir}/run"]
BEN = ["bench", "--json", "--steps", "10", "--sizes", "1", "--video-seconds", "0.1"]
BASES = {"signals": SIG, "simulate": SIM, "evaluate": EV, "paper": PAP, "bench": BEN,
         "modes": ["modes", "--json"]}


def with_flag(base, flag, value):
    """``base`` with ``flag`` set to ``value`` (replaced if present); ``=x`` glues it on."""
    args = list(base)
    if value is not None and value.startswith("="):
        args = [a for a in args if a != flag]
        return args + [flag + value]
    if flag in args:
        i = args.index(flag)
        if i + 1 < len(args) and not args[i + 1].startswith("--"):
            del args[i: i + 2]
        else:
            del args[i]
    return args + ([flag] if value is None else [flag, value])


# (command, flag, value, needle): the run of BASES[command] with flag = value must be
# refused, and the message must contain the needle.
FLAG_CASES = [
    # modes
    ("modes", "--json", "=yes", "--json"),
    ("modes", "--constraints", "{dir}/missing.toml", "not found"),
    ("modes", "--constraints", "{dir}", "cannot read"),
    ("modes", "--constraints", None, "expected one argument"),
    ("modes", "--bogus", None, "unrecognized"),
    # signals
    ("signals", "--schedule", "", "empty schedule"),
    ("signals", "--schedule", "0:wlak", "unknown mode 'wlak'"),
    ("signals", "--schedule", "5:bound", "must start at step 0"),
    ("signals", "--schedule", "0:bound,0:trot", "increase strictly"),
    ("signals", "--schedule", "0:[1,0,-1,0]", "2 CPGs"),
    ("signals", "--schedule", "0:bound,50:trot", "beyond --steps"),
    ("signals", "--schedule", "0:bound,123456789012345678901:trot", "too large"),
    ("signals", "--schedule", "0:[1,0,", "unbalanced"),
    ("signals", "--steps", "0", "--steps must be >= 1"),
    ("signals", "--steps", "ten", "--steps must be an integer"),
    ("signals", "--steps", "1.5", "--steps must be an integer"),
    ("signals", "--steps", "1000001", "--steps must be <="),
    ("signals", "--out", "{dir}/no/such/out.npz", "does not exist"),
    ("signals", "--out", "{dir}", "is a folder"),
    ("signals", "--A", "0", "A must be > 0"),
    ("signals", "--A", "1e400", "A must be finite"),
    ("signals", "--B", "-1", "B must be > 0"),
    ("signals", "--eps", "x", "eps must be a number"),
    ("signals", "--k", "nan", "k must be finite"),
    ("signals", "--dt", "0", "dt must be > 0"),
    ("signals", "--dt", "5", "diverged"),
    ("signals", "--dead-zone", "lower", "invalid choice"),
    ("signals", "--dead-zone-width", "-0.3", "dead_zone_width must be >= 0"),
    ("signals", "--tau", "0", "tau must be > 0"),
    # simulate
    ("simulate", "--robot", "nope", "unknown robot 'nope'"),
    ("simulate", "--mode", "wlak", "unknown mode"),
    ("simulate", "--mode", "[1,0]", "1 CPGs"),
    ("simulate", "--mode", "q01230", "5 CPGs"),
    ("simulate", "--schedule", "0:trot", "not allowed with argument --mode"),
    ("simulate", "--seconds", "0", "--seconds must be > 0"),
    ("simulate", "--seconds", "nan", "--seconds must be finite"),
    ("simulate", "--seconds", "1e9", "--seconds must be <= 3600"),
    ("simulate", "--seconds", "x", "--seconds must be a number"),
    ("simulate", "--seed", "-1", "--seed must be >= 0"),
    ("simulate", "--seed", "1.5", "--seed must be an integer"),
    ("simulate", "--seed", str(2**64), "--seed must be <="),
    ("simulate", "--frequency", "0", "--frequency must be > 0"),
    ("simulate", "--frequency", "11", "--frequency must be <= 10"),
    ("simulate", "--frequency", "inf", "--frequency must be finite"),
    ("simulate", "--single", "=1", "--single"),
    ("simulate", "--out", "{dir}/no/such/out.npz", "does not exist"),
    ("simulate", "--out", "{dir}", "is a folder"),
    ("simulate", "--hip-amplitude", "-0.1", "hip_amplitude must be in"),
    ("simulate", "--hip-amplitude", "2", "hip_amplitude must be in"),
    ("simulate", "--knee-lift", "nan", "knee_lift must be finite"),
    ("simulate", "--knee-lift", "x", "must be numbers"),
    ("simulate", "--duty-factor", "0", "duty_factor must be in (0, 1)"),
    ("simulate", "--duty-factor", "1", "duty_factor must be in (0, 1)"),
    ("simulate", "--A", "0", "A must be > 0"),
    ("simulate", "--A", "1e300", "diverged"),
    ("simulate", "--B", "0", "B must be > 0"),
    ("simulate", "--eps", "-1", "eps must be >= 0"),
    ("simulate", "--k", "-1", "k must be >= 0"),
    ("simulate", "--dt", "1e-9", "RK4 steps per control step"),
    ("simulate", "--dt", "0", "dt must be > 0"),
    ("simulate", "--dead-zone", "x", "invalid choice"),
    ("simulate", "--dead-zone-width", "nan", "dead_zone_width must be finite"),
    ("simulate", "--tau", "-1", "tau must be > 0"),
    # evaluate
    ("evaluate", "--robot", "nope", "unknown robot 'nope'"),
    ("evaluate", "--jobs", "0", "--jobs must be >= 1"),
    ("evaluate", "--jobs", "two", "--jobs must be an integer"),
    ("evaluate", "--jobs", "257", "--jobs must be <="),
    ("evaluate", "--seconds", "2.5", "settle time"),
    ("evaluate", "--seconds", "0", "--seconds must be > 0"),
    ("evaluate", "--seconds", "1e5", "--seconds must be <= 3600"),
    ("evaluate", "--seeds", "0", "--seeds must be >= 1"),
    ("evaluate", "--seeds", "x", "--seeds must be an integer"),
    ("evaluate", "--seeds", "101", "--seeds must be <= 100"),
    ("evaluate", "--frequency", "0", "--frequency must be > 0"),
    ("evaluate", "--frequency", "20", "--frequency must be <= 10"),
    ("evaluate", "--weights", "{dir}/missing.toml", "cannot read it"),
    ("evaluate", "--weights", "{dir}", "cannot read it"),
    ("evaluate", "--no-video", "=1", "--no-video"),
    ("evaluate", "--scenario", "icy", "unknown scenario 'icy'"),
    ("evaluate", "--scenario", None, "expected one argument"),
    ("evaluate", "--out", "{dir}/existing.txt", "is not a folder"),
    ("evaluate", "--out", "{dir}/existing.txt/run", "is not a folder"),
    ("evaluate", "--quiet", "=1", "--quiet"),
    ("evaluate", "--gaits", "{dir}/missing.toml", "cannot read it"),
    ("evaluate", "--gaits", "{dir}/existing.txt", "gaits file"),
    ("evaluate", "--speeds", "0.2,x", "--speeds"),
    ("evaluate", "--speeds", "-0.2", "--speeds must be > 0"),
    ("evaluate", "--criterion", "fast", "invalid choice"),
    ("evaluate", "--workers", "0", "--workers must be >= 1"),
    ("evaluate", "--scheduler", "tcp://127.0.0.1:1", "add --scenario"),
    ("evaluate", "--hip-amplitude", "3", "hip_amplitude must be in"),
    ("evaluate", "--knee-lift", "-1", "knee_lift must be in"),
    ("evaluate", "--duty-factor", "1.5", "duty_factor must be in"),
    ("evaluate", "--A", "1e300", "diverged"),  # found only by the simulation: still no folder
    ("evaluate", "--B", "x", "B must be a number"),
    ("evaluate", "--eps", "inf", "eps must be finite"),
    ("evaluate", "--k", "-2", "k must be >= 0"),
    ("evaluate", "--dt", "0", "dt must be > 0"),
    ("evaluate", "--dead-zone", "", "invalid choice"),
    ("evaluate", "--dead-zone-width", "x", "dead_zone_width must be a number"),
    ("evaluate", "--tau", "nan", "tau must be finite"),
    # paper
    ("paper", "--out", "{dir}/existing.txt", "is not a folder"),
    ("paper", "--out", "{dir}/existing.txt/run", "is not a folder"),
    ("paper", "--A", "0", "A must be > 0"),
    ("paper", "--B", "-1", "B must be > 0"),
    ("paper", "--eps", "x", "eps must be a number"),
    ("paper", "--k", "nan", "k must be finite"),
    ("paper", "--dt", "5", "diverged"),  # found mid-computation: still no folder
    ("paper", "--dead-zone", "lower", "invalid choice"),
    ("paper", "--dead-zone-width", "-1", "dead_zone_width must be >= 0"),
    ("paper", "--tau", "0", "tau must be > 0"),
    # bench
    ("bench", "--robot", "nope", "unknown robot 'nope'"),
    ("bench", "--json", "=1", "--json"),
    ("bench", "--suite", "=1", "--suite"),
    ("bench", "--scheduler", "tcp://127.0.0.1:1", "give --suite too"),
    ("bench", "--scale", "=1", "--scale"),
    ("bench", "--scale-modes", "trot", "give --scale too"),
    ("simulate", "--config", "{dir}/missing.toml", "not found"),
    ("simulate", "--config", "{dir}", "cannot read it"),
    ("simulate", "--set", "cpg.AA=1", "unknown parameter 'cpg.AA' (did you mean 'cpg.A'?)"),
    ("simulate", "--set", "cpg.A", "needs KEY=VALUE"),
    ("simulate", "--set", "cpg.A=-1", "cpg.A must be > 0"),
    ("simulate", "--set", "cpg.A=1_0", "cpg.A must be a number"),
    ("simulate", "--set", "seeds=2", "seeds is a setting of an evaluation"),
    ("simulate", "--set", "frequency_hz=1e-300", "RK4 network steps"),
    ("evaluate", "--config", "{dir}/existing.txt", "invalid TOML"),
    ("evaluate", "--set", "settle_cycles=1e12", "settle_cycles must be <= 1000"),
    ("evaluate", "--constraints", "{dir}/missing.toml", "not found"),
    ("evaluate", "--constraints", "{dir}/existing.txt", "not valid TOML"),
    ("bench", "--steps", "0", "--steps must be >= 1"),
    ("bench", "--steps", "x", "--steps must be an integer"),
    ("bench", "--steps", "20001", "--steps must be <="),
    ("bench", "--sizes", "1,x", "--sizes must be integers"),
    ("bench", "--sizes", "0", "--sizes must be integers"),
    ("bench", "--sizes", ",", "--sizes must be integers"),
    ("bench", "--sizes", "2000", "--sizes must be integers"),
    ("bench", "--video-seconds", "0", "--video-seconds must be > 0"),
    ("bench", "--video-seconds", "nan", "--video-seconds must be finite"),
    ("bench", "--video-seconds", "1e9", "--video-seconds must be <="),
    ("bench", "--rounds", "0", "--rounds must be >= 1"),
    ("bench", "--rounds", "x", "--rounds must be an integer"),
    ("bench", "--rounds", "51", "--rounds must be <="),
    ("bench", "--commands", "evaluat", "--commands must be a comma-separated list of evaluate"),
    ("bench", "--commands", ",", "--commands must be"),
    ("bench", "--evaluate-seconds", "2", "--evaluate-seconds must be >= 3"),
    ("bench", "--evaluate-seconds", "nan", "--evaluate-seconds must be finite"),
    ("bench", "--compare-jobs", "-1", "--compare-jobs must be >= 0"),
    ("bench", "--closed-loop-sims", "-1", "--closed-loop-sims must be integers from 1 to"),
    ("bench", "--closed-loop-sims", "32,2000", "--closed-loop-sims must be integers from 1 to"),
    ("bench", "--closed-loop-sims", "x", "--closed-loop-sims must be integers from 1 to"),
    ("bench", "--compare-jobs", "51", "--compare-jobs must be <="),
]

# A weights file with one bad field, given to `evaluate --weights`.
WEIGHTS_CASES = [
    ("stability", "stability = 'high'", "'stability' must be a number"),
    ("energy", "energy = -1", "'energy' must be >= 0"),
    ("speed", "speed = nan", "'speed' must be finite"),
    ("gait", "gait = [0.1]", "'gait' must be a number"),
    ("bool", "energy = true", "'energy' must be a number"),
    ("table", "[speed]\nvalue = 1", "'speed' must be a number"),
    ("unknown key", "stabilty = 0.3", "unknown key 'stabilty'"),
    ("all zero", "stability = 0\nenergy = 0\nspeed = 0\ngait = 0", "all weights are zero"),
    ("overflow", "stability = 1.7e308\nenergy = 1.7e308", "overflows"),
    ("not toml", "energy = = 1", "invalid TOML"),
    ("not utf-8", b"energy = 1\n\xff\xfe = 2\n", "not UTF-8"),
]

# A constraints file with one bad field, given to `modes --constraints`.
FIX = "[[constraint]]\nkind = 'fixed'\n"
CONSTRAINTS_CASES = [
    ("n", "n = 9", "n must be an integer from 1 to 8"),
    ("n type", "n = 'four'", "n must be an integer"),
    ("top-level key", "m = 1", "unknown top-level key(s) m"),
    ("constraint", "constraint = 5", "'constraint' must be an array of tables"),
    ("entry", "constraint = [1]", "a constraint must be a table"),
    ("kind missing", "[[constraint]]\ncpg = 1", "unknown kind None"),
    ("kind", "[[constraint]]\nkind = 'fixd'", "unknown kind 'fixd'"),
    ("name", "[[constraint]]\nkind = 'sum_zero'\nname = 5", "constraint[0]: name must be a string"),
    ("unknown field", FIX + "cpg = 1\nc = [1, 0]\nx = 1", "unknown field(s) x"),
    ("fixed.cpg missing", FIX + "c = [1, 0]", "needs cpg"),
    ("fixed.cpg", FIX + "cpg = 0\nc = [1, 0]", "cpg must be a CPG index >= 1"),
    ("fixed.cpg beyond n", FIX + "cpg = 5\nc = [1, 0]", "CPG 5 does not exist (n = 4)"),
    ("fixed.c", FIX + "cpg = 1\nc = [2, 0]", "c must be two of -1, 0, 1"),
    ("fixed.c bools", FIX + "cpg = 1\nc = [true, false]", "c must be two of -1, 0, 1"),
    ("sum_zero.columns", "[[constraint]]\nkind = 'sum_zero'\ncolumns = [3]", "columns must be 1 and/or 2"),
    ("sum_zero.columns float", "[[constraint]]\nkind = 'sum_zero'\ncolumns = [1.0]", "columns must be 1 and/or 2"),
    ("single_target.cpgs", "[[constraint]]\nkind = 'single_target'\ncpgs = [9]", "CPG 9 does not exist"),
    ("single_target.cpgs empty", "[[constraint]]\nkind = 'single_target'\ncpgs = []", "must not be empty"),
    ("distinct_targets.pairs", "[[constraint]]\nkind = 'distinct_targets'\npairs = [[1]]", "each pair needs two"),
    ("linear.expr", "[[constraint]]\nkind = 'linear'\nexpr = 'c21 +'", "no comparison"),
    ("linear.expr type", "[[constraint]]\nkind = 'linear'\nexpr = 5", "expr must be a string"),
    ("all.of", "[[constraint]]\nkind = 'all'\nof = []", "needs a non-empty list 'of'"),
    ("all.of entry", "[[constraint]]\nkind = 'all'\nof = [{kind = 'nope'}]", "of[0]: unknown kind 'nope'"),
    ("not toml", "n = = 4", "not valid TOML"),
    ("not utf-8", b"n = 4\n\xff\n", "cannot read constraints file"),
]


def _cases():
    out = {}
    for command, flag, value, needle in FLAG_CASES:
        # (simulate --schedule on top of the base's --mode: the two are mutually exclusive)
        out[f"{command} {flag}={value}"] = (with_flag(BASES[command], flag, value), needle, {})
    for label, text, needle in WEIGHTS_CASES:
        out[f"weights file: {label}"] = (with_flag(EV, "--weights", "{dir}/w.toml"), needle, {"w.toml": text})
    for label, text, needle in CONSTRAINTS_CASES:
        out[f"constraints file: {label}"] = (["modes", "--constraints", "{dir}/c.toml"], needle, {"c.toml": text})
    # no --mode and no --schedule at all
    out["simulate without --mode or --schedule"] = (
        ["simulate", "--seconds", "3", "--out", "{dir}/out.npz"], "one of the arguments --mode --schedule", {})
    out["simulate --schedule beyond the run"] = (
        ["simulate", "--schedule", "0:trot,5000:walk", "--seconds", "3", "--out", "{dir}/out.npz"],
        "beyond the run", {})
    return out


CASES = _cases()


@dataclasses.dataclass
class _Result:
    returncode: int
    stdout: str
    stderr: str


def _prepare(name, root: Path):
    args, needle, files = CASES[name]
    d = root / f"case{sorted(CASES).index(name):03d}"
    d.mkdir()
    (d / "existing.txt").write_text("not a folder\n")
    for fname, content in files.items():
        (d / fname).write_bytes(content if isinstance(content, bytes) else content.encode())
    return d, [a.replace("{dir}", str(d)) for a in args]


def _run_case(name, root: Path):
    d, argv = _prepare(name, root)
    before = sorted(p.relative_to(d) for p in d.rglob("*"))
    out, err = _io.StringIO(), _io.StringIO()
    cwd = os.getcwd()
    os.chdir(d)
    try:
        with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            warnings.simplefilter("default")
            try:
                code = main(argv)
            except BaseException:  # noqa: BLE001 - an escaped exception is a traceback for the user
                err.write(traceback.format_exc())
                code = -1
    finally:
        os.chdir(cwd)
    for w in caught:  # a warning printed by a real process is a stderr line too
        err.write(f"{w.filename}:{w.lineno}: {w.category.__name__}: {w.message}\n")
    after = sorted(p.relative_to(d) for p in d.rglob("*"))
    return _Result(code, out.getvalue(), err.getvalue()), before, after


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_input")
    return {name: _run_case(name, root) for name in CASES}


PROCESS_CASES = ["simulate --seconds=0", "evaluate --seeds=0", "weights file: not toml",
                 "simulate without --mode or --schedule"]


@pytest.mark.parametrize("name", PROCESS_CASES)
def test_bad_input_in_a_real_process(tmp_path, name):
    d, argv = _prepare(name, tmp_path)
    before = sorted(p.relative_to(d) for p in d.rglob("*"))
    res = subprocess.run([sys.executable, "-m", "cpg_mj", *argv], capture_output=True, text=True,
                         cwd=d, timeout=240, env={**os.environ, "PYTHONWARNINGS": "default"})
    after = sorted(p.relative_to(d) for p in d.rglob("*"))
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("cpg-mj: error: ") and CASES[name][1] in lines[0], lines
    assert res.stdout == "" and after == before


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_exit_2_no_traceback_no_file(results, name):
    res, before, after = results[name]
    needle = CASES[name][1]
    assert res.returncode == 2, (res.returncode, res.stdout[-500:], res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("cpg-mj: error: "), lines[0]
    assert needle in lines[0], (needle, lines[0])
    assert res.stdout == "", res.stdout
    assert after == before, f"left behind: {sorted(set(after) - set(before))}"


def test_every_flag_of_every_command_has_a_bad_value_case():
    """Adding a flag without a bad-input case above fails here."""
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    covered = {(c, f) for c, f, _, _ in FLAG_CASES}
    missing = []
    for command in ("modes", "signals", "simulate", "evaluate", "paper", "bench"):
        for action in sub.choices[command]._actions:
            for flag in action.option_strings:
                if flag.startswith("--") and flag != "--help" and (command, flag) not in covered:
                    missing.append(f"{command} {flag}")
    assert missing == []


# ----------------------------------------------------------- input files, in-process
@pytest.mark.parametrize("key", ["stability", "energy", "speed", "gait"])
@pytest.mark.parametrize("value", ["'x'", "-0.5", "nan", "-inf", "inf", "true", "[1]", "{a = 1}", "1979-05-27"])
def test_every_weights_key_refuses_every_bad_value(tmp_path, key, value):
    f = tmp_path / "w.toml"
    f.write_text(f"{key} = {value}\n")
    with pytest.raises(ParameterError) as e:
        load_weights(f)
    msg = str(e.value)
    assert str(f) in msg and repr(key) in msg and "\n" not in msg


def test_weights_file_with_good_values_loads(tmp_path):
    """The control for the cases above: a valid file is accepted and merged with the defaults."""
    f = tmp_path / "w.toml"
    f.write_text("energy = 2\ngait = 0\n")
    w = load_weights(f)
    assert w == Weights(energy=2.0, gait=0.0)


@pytest.mark.parametrize("label, text, needle", CONSTRAINTS_CASES, ids=[c[0] for c in CONSTRAINTS_CASES])
def test_constraints_file_fields_in_process(tmp_path, label, text, needle):
    f = tmp_path / "c.toml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ConstraintError) as e:
        load_constraints(f)
    msg = str(e.value)
    assert needle in msg and str(f) in msg and "\n" not in msg


def test_paper_constraints_file_loads():
    from cpg_mj.network.constraints import PAPER_CONSTRAINTS_FILE, enumerate_modes

    n, cons = load_constraints(PAPER_CONSTRAINTS_FILE)
    assert n == 4 and len(enumerate_modes(n, cons)) == 8


# ------------------------------------------------------------------------------- fuzz
TOKENS = ["walk", "trot", "bound", "gallop", "mode1", "mode4", "q", "q0231", "q0", "q4", "[", "]", ",", ":",
          "-1", "0", "1", "2", "-", "+", "1e400", "1.0", "True", "None", "((", ")", "'", '"', "\x00", "\n",
          " ", "\t", "٣", "é", "9" * 25, "9" * 5000, "...", "lambda", "__import__('os')", "{", "}", "j", "*",
          "[1,0,-1,0,0,1,0,-1]", "[1,0]", "[[1,0]]", "[" * 50]


def fuzz_strings(seed, count, max_tokens=8):
    rng = random.Random(seed)
    chars = string.printable + "٣é\x00"
    for _ in range(count):
        if rng.random() < 0.3:
            yield "".join(rng.choice(chars) for _ in range(rng.randint(0, 40)))
        else:
            yield "".join(rng.choice(TOKENS) for _ in range(rng.randint(0, max_tokens)))


def assert_only(expected, fn, arg):
    try:
        return fn(arg)
    except expected as e:
        assert "\n" not in str(e), repr(str(e))
        return None
    except Exception as e:  # noqa: BLE001 - the point of the test
        raise AssertionError(f"{fn.__qualname__}({arg!r:.120}) raised {type(e).__name__}: {e}") from e


def test_fuzz_parse_mode_raises_only_mode_errors():
    valid = 0
    for text in fuzz_strings(11, 3000):
        m = assert_only(ModeError, parse_mode, text)
        if m is not None:
            valid += 1
            assert isinstance(m, TransitionMatrix) and m.n >= 1
            assert parse_mode(str(list(m.flat))) == m or parse_mode(str(list(m.flat))).c == m.c
    assert valid > 20  # the generator does reach valid modes


def mutate(rng, text, chars=string.printable + "٣é\x00"):
    """``text`` with up to two random characters inserted, deleted or replaced."""
    for _ in range(rng.randint(0, 2)):
        i = rng.randint(0, len(text))
        op = rng.randrange(3)
        if op == 0:
            text = text[:i] + rng.choice(chars) + text[i:]
        elif op == 1:
            text = text[:i] + text[i + 1:]
        else:
            text = text[:i] + rng.choice(chars) + text[i + 1:]
    return text


def test_fuzz_parse_schedule_entries_raise_only_schedule_errors():
    """Structured STEP:MODE lists (the plain-string fuzz is in test_schedule_phase.py)."""
    rng = random.Random(12)
    steps = ["0", "1", "10", "1500", "2000", "-1", "007", "1e3", "٣", "", " 5 ", "9" * 19, "9" * 5000, "x"]
    names = ["walk", "trot", "bound", "gallop", "mode1", "mode2", "mode3", "mode4", "q0231", "q0000",
             "[1,0,-1,0,0,1,0,-1]", "[1, 0, 0, 1, -1, 0, 0, -1]", "q01", "[1,0]"]
    modes = [mutate(rng, rng.choice(names)) for _ in range(300)] + list(fuzz_strings(13, 100, max_tokens=3))
    valid = 0
    for _ in range(3000):
        entries = [f"{rng.choice(steps)}:{rng.choice(modes)}" for _ in range(rng.randint(1, 4))]
        if rng.random() < 0.5:
            entries[0] = "0:" + entries[0].split(":", 1)[1]
        s = assert_only(ScheduleError, parse_schedule, ",".join(entries))
        if s is not None:
            valid += 1
            assert isinstance(s, Schedule) and s.entries[0][0] == 0
            assert list(s.switch_steps()) == sorted(set(s.switch_steps()))
    assert valid > 50


def test_fuzz_linear_expressions_raise_only_constraint_errors():
    rng = random.Random(14)
    toks = ["c11", "c12", "c21", "c22", "c31", "c42", "c91", "c01", "c13", "c٣1", "2*", "3 *", "*", "+", "-",
            " ", "==", "!=", "<", "<=", ">", ">=", "in", "not in", "not", "[", "]", ",", "1", "-1", "0", "x",
            "9" * 30, "9" * 5000, "=", "!", "\n", "c", "1_0"]
    ops = ["==", "!=", "<", "<=", ">", ">=", "in", "not in", "not  in", "=", "=>"]

    def near_valid():
        lhs = ""
        for k in range(rng.randint(1, 3)):
            sign = rng.choice(["+ ", "- "]) if k else rng.choice(["", "-"])
            lhs += f"{sign}{rng.choice(['', '2*', '3 * '])}c{rng.randint(0, 9)}{rng.choice('1122' + '3')} "
        op = rng.choice(ops)
        rhs = (f"[{', '.join(str(rng.randint(-2, 2)) for _ in range(rng.randint(0, 3)))}]" if "in" in op
               else str(rng.randint(-3, 3)))
        return mutate(rng, f"{lhs}{op} {rhs}") if rng.random() < 0.4 else f"{lhs}{op} {rhs}"

    C = all_matrices(4)
    valid = 0
    for i in range(3000):
        expr = ("".join(rng.choice(string.printable) for _ in range(rng.randint(0, 30))) if i % 4 == 0
                else "".join(rng.choice(toks) for _ in range(rng.randint(0, 9))) if i % 4 == 1
                else near_valid())
        c = assert_only(ConstraintError, Linear, expr)
        if c is not None:
            mask = assert_only(ConstraintError, c.mask, C)
            if mask is not None:
                valid += 1
                assert mask.shape == (C.shape[0],) and mask.dtype == bool
    for bad in (None, 5, b"c11 == 1", ["c11 == 1"]):
        assert assert_only(ConstraintError, Linear, bad) is None
    assert valid > 50


def test_fuzz_from_flat_raises_only_mode_errors():
    rng = random.Random(15)
    atoms = [-1, 0, 1, 2, -2, 10**30, True, False, 0.0, 1.0, float("nan"), None, "1", "0", b"1", np.int64(1),
             np.int8(-1), np.float64(0.0), np.bool_(True), [1], (0,), {}, object(), 1j]
    valid = 0
    for _ in range(3000):
        flat = [rng.choice(atoms) if rng.random() < 0.3 else rng.choice([-1, 0, 1]) for _ in range(rng.randint(0, 9))]
        r = rng.random()
        arg = tuple(flat) if r < 0.2 else iter(flat) if r < 0.3 else np.array(flat, dtype=object) if r < 0.35 else flat
        m = assert_only(ModeError, TransitionMatrix.from_flat, arg)
        if m is not None:
            valid += 1
            assert list(m.flat) == [int(v) for v in flat] and 2 * m.n == len(flat)
    for bad in (None, 5, 1.5, "1,0", b"\x01\x00", object(), {1: 0}):
        assert assert_only(ModeError, TransitionMatrix.from_flat, bad) is None
    assert valid > 50


def test_cli_errors_are_cpgmj_errors():
    """The base class the CLI turns into one line: every documented error derives from it."""
    for cls in (ModeError, ScheduleError, ConstraintError, ParameterError):
        assert issubclass(cls, CpgMjError)
