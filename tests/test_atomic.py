"""Nothing lost: every result file goes through cpg_mj.util.io, and a killed writer leaves either
the complete old file or the complete new one, never a partial file that looks like a result.

* An audit of the package source: no module but io.py opens a file for writing or calls a
  writer (savez, savefig, write_text, imwrite, ...) outside an ``io.atomic_path`` block.
* A writer process rewriting a large npz or JSON file through ``io.save_npz`` /
  ``io.write_json`` is SIGKILLed at random moments (fixed seed): the destination then
  parses completely as one version, no older than the last write that returned.
* Readers refuse a run folder whose manifest is missing, unreadable, or not "complete".
"""

import ast
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cpg_mj
from cpg_mj.studies import report
from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

PACKAGE = Path(cpg_mj.__file__).resolve().parent

WRITER_ATTRS = {"savez", "savez_compressed", "save", "savefig", "write_text", "write_bytes", "imwrite",
                "get_writer", "write_frames", "to_csv", "dump", "tofile", "mkstemp"}
ROUTED_MODULE = "io"  # io.save_npz / io.write_text / io.write_json are the atomic helpers
ALLOWED = {
    # sweep.py's lock file: opened in append mode only to hold an flock; empty, not a result.
    ("sweep.py", "__enter__", "open"),
}


def _writes(call: ast.Call) -> str | None:
    """The writer a call is, or None for reads and unrelated calls."""
    f = call.func
    if isinstance(f, ast.Name) and f.id == "open":
        mode = call.args[1] if len(call.args) > 1 else next((k.value for k in call.keywords if k.arg == "mode"), None)
        if mode is None:
            return None
        text = mode.value if isinstance(mode, ast.Constant) and isinstance(mode.value, str) else "w?"
        return "open" if set(text) & set("wax+") else None
    if isinstance(f, ast.Attribute) and f.attr in WRITER_ATTRS:
        if isinstance(f.value, ast.Name) and f.value.id == ROUTED_MODULE:
            return None
        if f.attr == "dump" and not (isinstance(f.value, ast.Name) and f.value.id in ("json", "pickle", "np")):
            return None
        return f.attr
    return None


def _unrouted_writers(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []

    def visit(node, atomic: bool, func: str):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            func = node.name
        if isinstance(node, ast.With):
            for item in node.items:
                e = item.context_expr
                if isinstance(e, ast.Call) and isinstance(e.func, ast.Attribute) and e.func.attr == "atomic_path":
                    atomic = True
        if isinstance(node, ast.Call) and not atomic:
            w = _writes(node)
            if w and (path.name, func, w) not in ALLOWED:
                found.append(f"{path.name}:{node.lineno} {func}(): {w}")
        for child in ast.iter_child_nodes(node):
            visit(child, atomic, func)

    visit(tree, False, "<module>")
    return found


def test_every_result_writer_goes_through_io():
    found = []
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name != "io.py":
            found += _unrouted_writers(path)
    assert found == [], "direct writers outside cpg_mj.util.io: " + "; ".join(found)


def test_the_audit_sees_a_direct_writer(tmp_path):
    """The audit itself can fail: a module with a plain write is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy as np\n"
                   "def f(p, a):\n    np.savez(p, a=a)\n    open(p, 'w').write('x')\n"
                   "def g(p, fig):\n    with io.atomic_path(p) as t:\n        fig.savefig(t)\n"
                   "def h(p):\n    return open(p).read(), io.write_text(p, 'x')\n")
    assert _unrouted_writers(bad) == ["bad.py:3 f(): savez", "bad.py:4 f(): open"]


# ----------------------------------------------------------------- in-process faults
def test_exception_mid_write_keeps_the_old_file_and_no_temporary(tmp_path):
    dest = tmp_path / "r.json"
    io.write_json(dest, {"version": 1})
    with pytest.raises(RuntimeError):
        with io.atomic_path(dest) as tmp:
            tmp.write_text('{"version": 2, "trunc')
            raise RuntimeError("writer died")
    assert json.loads(dest.read_text()) == {"version": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_failed_rename_keeps_the_old_file(tmp_path, monkeypatch):
    dest = tmp_path / "r.npz"
    io.save_npz(dest, a=np.arange(3))

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        io.save_npz(dest, a=np.arange(5))
    monkeypatch.undo()
    with np.load(dest) as d:
        assert d["a"].tolist() == [0, 1, 2]
    assert io.stale_temporaries(tmp_path) == []


def test_result_files_get_ordinary_permissions(tmp_path):
    mask = os.umask(0)
    os.umask(mask)
    io.save_npz(tmp_path / "a.npz", a=np.zeros(2))
    io.write_json(tmp_path / "a.json", {})
    for name in ("a.npz", "a.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~mask


def test_temporaries_never_look_like_results(tmp_path):
    """A leftover temporary is hidden and ends in .tmp: *.npz / *.json patterns skip it."""
    dest = tmp_path / "rec.npz"
    with pytest.raises(KeyboardInterrupt):
        with io.atomic_path(dest, ".npz") as tmp:
            name = tmp.name
            raise KeyboardInterrupt
    assert name.startswith(".rec.npz.") and name.endswith(".npz.tmp")
    # simulate a SIGKILL leftover with that very name
    (tmp_path / name).write_bytes(b"PK\x03\x04 partial")
    assert sorted(tmp_path.glob("*.npz")) == [] and sorted(tmp_path.rglob("*.npz")) == []
    assert io.stale_temporaries(tmp_path) == [tmp_path / name]


# ------------------------------------------------------------------- killed writers
WRITER = r"""
import sys
import types
from pathlib import Path
import numpy as np
# cpg_mj.util.io itself, without the package's __init__ (which imports MuJoCo, SciPy,
# Matplotlib and the whole API, seconds per process, none of it used by io.py)
pkg = types.ModuleType("cpg_mj")
pkg.__path__ = [sys.argv[5]]
sys.modules["cpg_mj"] = pkg
from cpg_mj.util import io
assert io.__file__.startswith(sys.argv[5])

kind, dest, n = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
k = int(sys.argv[4])
print("ready", flush=True)
while True:
    k += 1
    data = np.random.default_rng(k).standard_normal(n)
    if kind == "npz":
        io.save_npz(dest, version=np.int64(k), data=data)
    else:
        io.write_json(dest, {"version": k, "data": data.tolist()})
    print(k, flush=True)
"""

SIZES = {"npz": 2_000_000, "json": 150_000}  # 16 MB of float64; about 3 MB of JSON text


def payload(kind, k):
    data = np.random.default_rng(k).standard_normal(SIZES[kind])
    return data if kind == "npz" else data.tolist()


def read_version(kind, path: Path) -> int:
    """Parse the whole file; it must be exactly one version's content."""
    if kind == "npz":
        with np.load(path) as d:
            k = int(d["version"])
            assert np.array_equal(d["data"], payload(kind, k)), f"data of version {k} is not intact"
    else:
        d = json.loads(path.read_text())
        k = int(d["version"])
        assert d["data"] == payload(kind, k), f"data of version {k} is not intact"
    return k


@pytest.mark.parametrize("kind", ["npz", "json"])
def test_sigkill_at_random_moments_leaves_old_or_new_complete(tmp_path, kind):
    rng = random.Random(20261213 + len(kind))
    leftovers = 0
    for trial in range(6):
        d = tmp_path / f"trial{trial}"
        d.mkdir()
        dest = d / f"result.{kind}"
        start = 0
        if trial % 3 != 2:  # most trials replace an existing version 0; some start from nothing
            io.save_npz(dest, version=np.int64(0), data=payload(kind, 0)) if kind == "npz" else \
                io.write_json(dest, {"version": 0, "data": payload(kind, 0)})
        proc = subprocess.Popen([sys.executable, "-c", WRITER, kind, str(dest), str(SIZES[kind]), str(start),
                                 str(PACKAGE)],
                                stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "ready"
            time.sleep(rng.uniform(0.0, 0.8))
        finally:
            proc.send_signal(signal.SIGKILL)
            out, _ = proc.communicate(timeout=60)
        assert proc.returncode == -signal.SIGKILL
        acked = [int(x) for x in out.split()]
        last = acked[-1] if acked else (0 if dest.exists() or trial % 3 != 2 else None)
        if not dest.exists():
            # absent only if it never existed and no write completed
            assert trial % 3 == 2 and not acked
        else:
            k = read_version(kind, dest)
            # the last acknowledged version or the one being written when killed: never older
            assert last is not None and k in (last, last + 1), (k, acked[-3:])
        # nothing else that matches a result pattern; leftovers are hidden .tmp files
        assert [p.name for p in d.glob(f"*.{kind}")] == ([dest.name] if dest.exists() else [])
        stale = io.stale_temporaries(d)
        assert sorted(p for p in d.iterdir() if p != dest) == stale
        for p in stale:
            assert p.name.startswith(f".{dest.name}.") and p.name.endswith(".tmp")
        leftovers += len(stale)
    print(f"{kind}: {leftovers} of 6 kills landed mid-write")


# ------------------------------------------------------------------------ readers
def fake_run(folder: Path, status="complete", scores=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    io.write_json(folder / "scores.json", scores or {"selected": "trot", "modes": []})
    sha = hashlib.sha256((folder / "scores.json").read_bytes()).hexdigest()
    manifest = {"files": {"scores.json": sha}}
    if status is not None:
        manifest["status"] = status
    io.write_json(folder / report.MANIFEST, manifest)
    return folder


def test_read_run_accepts_a_complete_folder(tmp_path):
    assert report.read_run(fake_run(tmp_path / "r"))["selected"] == "trot"


def test_read_run_refuses_a_folder_without_manifest(tmp_path):
    run = fake_run(tmp_path / "r")
    (run / report.MANIFEST).unlink()
    with pytest.raises(CpgMjError, match="no manifest.json: the run did not complete"):
        report.read_run(run)


@pytest.mark.parametrize("status", ["running", "failed", "", None])
def test_read_run_refuses_a_run_that_did_not_complete(tmp_path, status):
    run = fake_run(tmp_path / "r", status=status)
    with pytest.raises(CpgMjError, match="not complete"):
        report.read_run(run)


@pytest.mark.parametrize("text", ['{"status": "comp', "[1, 2]", "", "\xff"])
def test_read_run_refuses_an_unreadable_manifest(tmp_path, text):
    run = fake_run(tmp_path / "r")
    (run / report.MANIFEST).write_bytes(text.encode("latin-1"))
    with pytest.raises(CpgMjError):
        report.read_run(run)


def test_read_run_refuses_scores_that_are_not_the_manifests(tmp_path):
    run = fake_run(tmp_path / "r")
    io.write_json(run / "scores.json", {"selected": "walk", "modes": []})
    with pytest.raises(CpgMjError, match="does not match the manifest"):
        report.read_run(run)
    (run / "scores.json").unlink()
    with pytest.raises(CpgMjError, match="scores.json is unreadable"):
        report.read_run(run)


def test_rerun_into_a_folder_invalidates_it_until_it_completes(tmp_path):
    from cpg_mj.selection.evaluation import EvalConfig
    from cpg_mj.sim.config import SimConfig

    run = fake_run(tmp_path / "r")
    report.prepare_run_dir(run, EvalConfig(sim=SimConfig(seconds=3.0), seeds=1), video=False)
    with pytest.raises(CpgMjError, match="did not complete"):
        report.read_run(run)
