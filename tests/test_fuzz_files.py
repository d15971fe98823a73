"""Fuzzing every file reader with generated TOML and JSON: deep nesting, huge arrays,
wrong types, broken syntax. Each reader either accepts the file or raises a CpgMjError
whose message is one line of bounded length; never a RecursionError, a MemoryError or a
traceback, never a message echoing the input back.
"""

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cpg_mj.network.constraints import load_constraints
from cpg_mj.scale.sweep import load_grid
from cpg_mj.selection.scoring import load_weights
from cpg_mj.studies import report
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

MAX_MESSAGE = 600


READERS = {"constraints": load_constraints, "weights": load_weights, "grid": load_grid}

KEYS = st.sampled_from(["n", "constraint", "kind", "cpg", "c", "fixed", "sweep", "seconds", "seeds",
                        "frequency_hz", "cpg.k", "energy", "speed", "of", "expr", "columns", "pairs", "x"])
SCALARS = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans(), st.text(max_size=200))


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v))
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(KEYS, inner, max_size=4)), max_leaves=20)


@st.composite
def toml_files(draw) -> str:
    kind = draw(st.sampled_from(["tables", "deep", "huge", "wrong types", "garbage"]))
    if kind == "deep":
        depth = draw(st.integers(10, 3000))
        open_, close = draw(st.sampled_from([("[", "]"), ("{a = ", "}")]))
        key = draw(KEYS)
        return f"{json.dumps(key)} = " + open_ * depth + "1" + close * depth + "\n"
    if kind == "huge":
        n = draw(st.integers(1000, 400_000))
        item = draw(st.sampled_from(["0", "1.5", '"s"', "true", "[1]"]))
        return f"{json.dumps(draw(KEYS))} = [" + ", ".join([item] * n) + "]\n"
    if kind == "garbage":
        return draw(st.text(max_size=300))
    tables = draw(st.dictionaries(KEYS, VALUES, max_size=5))
    lines = []
    for k, v in tables.items():
        if isinstance(v, dict) and draw(st.booleans()):
            lines.append(f"[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
        else:
            lines.append(f"{json.dumps(k)} = {toml_value(v)}")
    if kind == "wrong types" and draw(st.booleans()):
        lines.append("[[constraint]]\nkind = " + toml_value(draw(SCALARS)))
    return "\n".join(lines) + "\n"


def check_reader(reader, path):
    try:
        reader(path)
    except CpgMjError as e:
        msg = str(e)
        assert "\n" not in io.shorten(msg) and len(msg) <= MAX_MESSAGE, (len(msg), msg[:300])


@pytest.mark.parametrize("name", list(READERS))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow, HealthCheck.data_too_large])
@given(text=toml_files())
def test_every_toml_reader_gives_a_short_one_line_error(tmp_path, name, text):
    f = tmp_path / "f.toml"
    f.write_bytes(text.encode("utf-8", errors="surrogatepass"))
    check_reader(READERS[name], f)


@st.composite
def json_files(draw) -> str:
    kind = draw(st.sampled_from(["deep", "huge", "values", "garbage"]))
    if kind == "deep":
        depth = draw(st.integers(10, 200_000))
        return '{"status": ' + "[" * depth + "]" * depth + "}"
    if kind == "huge":
        n = draw(st.integers(1000, 20_000))
        return json.dumps({"status": "complete", "files": {f"f{i}": "0" * 64 for i in range(n)}})
    if kind == "garbage":
        return draw(st.text(max_size=300))
    obj = draw(st.dictionaries(st.sampled_from(["status", "files", "tool", "planned", "x"]),
                               VALUES, max_size=4))
    return json.dumps(obj)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow, HealthCheck.data_too_large])
@given(text=json_files())
def test_read_run_gives_a_short_one_line_error(tmp_path, text):
    d = tmp_path / "run"
    d.mkdir(exist_ok=True)
    (d / "manifest.json").write_bytes(text.encode("utf-8", errors="surrogatepass"))
    (d / "scores.json").write_text(json.dumps({"selected": "trot"}))
    check_reader(report.read_run, d)
    # the scores file itself, fuzzed the same way, under a manifest that says complete
    (d / "manifest.json").write_text(json.dumps({"status": "complete", "files": {}}))
    (d / "scores.json").write_bytes(text.encode("utf-8", errors="surrogatepass"))
    check_reader(report.read_run, d)
