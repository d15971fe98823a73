"""Atomic result files: a reader sees the old file or the complete new one, never half.

Each writer writes a temporary file in the destination folder, flushes and fsyncs it,
then renames it over the destination (``os.replace`` is atomic on POSIX) and fsyncs the
folder, so that the rename itself survives a crash.

A writer killed mid-write (SIGKILL, power loss) leaves at most a temporary file named
``.<name>.<random><suffix>.tmp``: hidden and ending in ``.tmp``, so no ``*.npz``,
``*.json`` or ``*.png`` pattern (``glob``, ``pathlib``, a shell) takes it for a result.
:func:`stale_temporaries` lists such leftovers.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import tempfile
import tomllib
from collections.abc import Mapping
from io import StringIO as _StringIO
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import CpgMjError


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


class OutputError(CpgMjError, OSError):
    """A result file or folder cannot be written."""


def ensure_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) or raise :class:`OutputError` saying why."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create folder {p}: {e.strerror or e}") from None
    if not os.access(p, os.W_OK):
        raise OutputError(f"folder {p} is not writable")
    return p


def check_writable(path: str | Path) -> Path:
    """Check before any work that ``path`` can be written; returns it as a Path."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise OutputError(f"{p} is a folder, expected a file path")
    if not parent.is_dir():
        raise OutputError(f"cannot write {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise OutputError(f"cannot write {p}: permission denied")
    return p


TEMP_SUFFIX = ".tmp"
"""Every temporary file of :func:`atomic_path` ends in this (and starts with a dot)."""


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a folder; the rename is atomic all the same
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file is ``.<name>.<random><suffix>.tmp``: it ends in ``.tmp`` so that a
    leftover is never matched as a result, so writers must name their format explicitly
    rather than infer it from the extension. On any exception it is removed and ``path``
    is left as it was.
    """
    dest = Path(path)
    parent = dest.parent if str(dest.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=suffix + TEMP_SUFFIX, dir=parent)
    except OSError as e:
        raise OutputError(f"cannot write {dest}: {e.strerror or e}") from None
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are ordinary files
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(parent)


def stale_temporaries(folder: str | Path) -> list[Path]:
    """Temporary files left in ``folder`` (recursively) by writers that were killed."""
    return sorted(p for p in Path(folder).rglob(f".*{TEMP_SUFFIX}") if p.is_file())


def check_dir_creatable(path: str | Path) -> Path:
    """Check before any work that folder ``path`` is writable or can be created.

    Creates nothing. Raises :class:`OutputError` saying why not.
    """
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise OutputError(f"{p} exists and is not a folder")
        if not os.access(p, os.W_OK):
            raise OutputError(f"folder {p} is not writable")
        return p
    ancestor = p.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"cannot create folder {p}: {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK):
        raise OutputError(f"cannot create folder {p}: {ancestor} is not writable")
    return p


def save_npz(path: str | Path, **arrays) -> Path:
    """Write arrays to ``path`` (.npz, uncompressed) atomically."""
    with atomic_path(path, ".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    return Path(path)


def save_recording(path: str | Path, rec) -> Path:
    """Write a :class:`~cpg_mj.recording.Recording` (or a mapping of its fields) as npz, atomically."""
    return save_npz(path, **{k: np.asarray(v) for k, v in rec.items()})


def write_text(path: str | Path, text: str) -> Path:
    """Write text to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


# ------------------------------------------------------------------------ serialization
# One convention for every result file: JSON has no infinity or NaN, so non-finite floats
# are written as the strings "inf", "-inf" and "nan" (in scores.json, manifests, sweep
# tables, the paper's summary); CSV writes floats with repr() (so "inf", "nan" too),
# None as an empty cell and lists or dicts as JSON. `decode_non_finite` reads them back.

NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def json_safe(v):
    """``v`` with tuples as lists, numpy values as Python ones, paths as strings and
    non-finite floats as ``"inf"``, ``"-inf"``, ``"nan"``; containers converted inside."""
    if isinstance(v, Mapping):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (tuple, list, np.ndarray)):
        return [json_safe(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def decode_non_finite(v, keep=("name", "fall_reasons", "fall_reason", "why", "mode", "selected")):
    """Inverse of :func:`json_safe`'s strings: ``"inf"`` -> ``inf`` except under keys in
    ``keep`` (names and reasons stay text)."""
    def walk(x, key):
        if isinstance(x, dict):
            return {k: walk(y, k) for k, y in x.items()}
        if isinstance(x, list):
            return x if key in keep else [walk(y, key) for y in x]
        if isinstance(x, str) and key not in keep and x in NON_FINITE:
            return NON_FINITE[x]
        return x

    return walk(v, "")


def dumps_json(obj) -> str:
    """``obj`` as indented JSON text in the convention above."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n"


def csv_value(v):
    """One CSV cell: floats by ``repr`` (``inf``, ``nan``), None empty, lists/dicts as JSON."""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if v is None:
        return ""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(json_safe(v), allow_nan=False)
    if isinstance(v, np.generic):
        return v.item()
    return v


def csv_text(columns, rows) -> str:
    """CSV text: a header of ``columns`` and one line per row (a mapping), cells by :func:`csv_value`."""
    buf = _StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([csv_value(r.get(c)) for c in columns])
    return buf.getvalue()


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented JSON atomically (non-finite floats as strings, see above)."""
    return write_text(path, dumps_json(obj))


# ------------------------------------------------------------------------ reading
MAX_INPUT_BYTES = 16 * 2**20
"""Largest configuration, constraints, weights, grid or manifest file read (bytes)."""

MAX_NESTING = 32
"""Deepest nesting of arrays or tables accepted in an input file; Python's TOML and JSON
parsers recurse, so a value inside 500 brackets would raise RecursionError."""


def _depth_ok(obj, limit: int) -> bool:
    stack = [(obj, 0)]
    while stack:
        x, d = stack.pop()
        if d > limit:
            return False
        if isinstance(x, dict):
            stack.extend((y, d + 1) for y in x.values())
        elif isinstance(x, list):
            stack.extend((y, d + 1) for y in x)
    return True


def _lexical_depth(text: str) -> int:
    depth = best = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth = max(depth - 1, 0)
    return best


def read_input(path: str | Path, what: str, error=CpgMjError) -> str:
    """The text of a user's input file, or ``error`` with one line saying why not."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if p.is_dir():
            raise error(f"{what} {p}: cannot read it (is a folder)")
        if size > MAX_INPUT_BYTES:
            raise error(f"{what} {p}: {size} bytes, larger than the {MAX_INPUT_BYTES // 2**20} MB an input file may be")
        raw = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} {p}: not found") from None
    except OSError as e:
        raise error(f"{what} {p}: cannot read it ({e.strerror or e})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{what} {p}: not UTF-8 text ({e.reason} at byte {e.start})") from None


def parse_toml(text: str, where: str, error=CpgMjError) -> dict:
    """Parse TOML text; any failure (syntax, nesting, size) is one line of ``error``."""
    if _lexical_depth(text) > MAX_NESTING:
        raise error(f"{where}: nests arrays or tables deeper than {MAX_NESTING} levels")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = " ".join(str(e).split())
        raise error(f"{where}: invalid TOML: {msg[:200]}") from None
    except (RecursionError, MemoryError):
        raise error(f"{where}: too deeply nested or too large to read") from None
    if not _depth_ok(data, MAX_NESTING):
        raise error(f"{where}: nests arrays or tables deeper than {MAX_NESTING} levels")
    return data


def read_toml(path: str | Path, what: str, error=CpgMjError) -> dict:
    """Read a TOML input file (size, encoding, syntax and nesting checked; one-line errors)."""
    p = Path(path)
    return parse_toml(read_input(p, what, error), f"{what} {p}", error)


def read_json(path: str | Path, what: str, error=CpgMjError):
    """Read a JSON file this tool wrote (size and nesting checked; one-line errors)."""
    p = Path(path)
    text = read_input(p, what, error)
    if _lexical_depth(text) > 4 * MAX_NESTING:
        raise error(f"{what} {p}: nests deeper than {4 * MAX_NESTING} levels")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{what} {p}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except (RecursionError, MemoryError):
        raise error(f"{what} {p}: too deeply nested or too large to read") from None
