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
import re
import reprlib
import stat
import tempfile
import tomllib
import zipfile
from collections.abc import Mapping
from io import StringIO as _StringIO
from pathlib import Path
from typing import Iterator

import numpy as np

from cpg_mj.util.errors import CpgMjError


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


class OutputError(CpgMjError, OSError):
    """A result file or folder cannot be written."""


def file_name_part(text: str) -> str:
    """``text`` with every character but letters, digits, ``-``, ``_`` and ``.`` made ``_``:
    a robot's name as part of a default folder name."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(text))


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


TEMP_EXTRA = 24
"""Characters :func:`atomic_path` adds to a name for its temporary (``.``, ``.``, 8
random characters, up to ``.npz``, ``.tmp``, with a margin)."""


def check_name_lengths(path: str | Path, extra: int = TEMP_EXTRA) -> Path:
    """Refuse, before any work, a path whose names the file system cannot hold.

    Each component must fit ``NAME_MAX`` (the last one with room for ``extra``
    characters of a temporary name) and the whole path ``PATH_MAX``.
    """
    p = Path(path)
    if not str(path).strip():
        raise OutputError("an empty output path is not allowed (it would mean the current folder)")
    try:
        name_max = os.pathconf(_existing_ancestor(p), "PC_NAME_MAX")
        path_max = os.pathconf(_existing_ancestor(p), "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    parts = p.parts
    for i, part in enumerate(parts):
        room = extra if i == len(parts) - 1 else 0
        if len(os.fsencode(part)) + room > name_max:
            raise OutputError(f"name too long ({len(os.fsencode(part))} bytes, at most {name_max - room}): "
                              f"{excerpt(part)}")
    if len(os.fsencode(str(p.absolute()))) + extra + 64 > path_max:
        raise OutputError(f"path too long (at most about {path_max - extra - 64} bytes): {excerpt(str(p))}")
    return p


def _existing_ancestor(p: Path) -> Path:
    a = p.absolute()
    while not a.exists() and a != a.parent:
        a = a.parent
    return a if a.is_dir() else a.parent


def check_writable(path: str | Path, ours: tuple[str, ...] | None = None) -> Path:
    """Check before any work that ``path`` can be written; returns it as a Path.

    With ``ours`` (array names), an existing file is replaced only if it is an ``.npz``
    holding those arrays, i.e. this tool's earlier output of that kind; any other file
    (a user's notes, another program's data) is refused."""
    p = check_name_lengths(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise OutputError(f"{p} is a folder, expected a file path")
    if ours is not None and (p.exists() or p.is_symlink()):
        _check_ours(p, ours)
    if not parent.is_dir():
        raise OutputError(f"cannot write {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise OutputError(f"cannot write {p}: permission denied")
    return p


def _check_ours(p: Path, keys: tuple[str, ...]) -> None:
    refuse = OutputError(f"{p} exists and is not a file this tool wrote (an .npz with "
                         f"{', '.join(keys)}): not replaced; choose another --out or remove it")
    if p.is_symlink() or not p.is_file():
        raise refuse
    try:
        with zipfile.ZipFile(p) as z:
            names = {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, zipfile.BadZipFile, ValueError):
        raise refuse from None
    if not set(keys) <= names:
        raise refuse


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
    except OutputError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    except OSError as e:  # a full disk, a folder where the file should go, ...: one line
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"cannot write {dest}: {e.strerror or e}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(parent)


_TEMP_RANDOM = r"[A-Za-z0-9_]{1,32}"  # tempfile's random part (8 of [a-z0-9_])


def is_temporary(path: str | Path, names=None) -> bool:
    """Whether ``path`` is exactly the name :func:`atomic_path` gives a temporary file.

    ``.<name>.<random characters><suffix>.tmp`` with ``suffix`` one of those this
    package's writers use ("", ".npz", ".png", ".mp4"). With ``names`` (an iterable of
    file names or a callable taking a name), ``<name>`` must also be one of them, so that
    a clean-up removes only temporaries of files it writes itself.
    """
    m = re.fullmatch(r"\.(?P<name>.+)\." + _TEMP_RANDOM + r"(?:\.npz|\.png|\.mp4)?" + re.escape(TEMP_SUFFIX),
                     Path(path).name, re.DOTALL)
    if not m:
        return False
    if names is None:
        return True
    return names(m.group("name")) if callable(names) else m.group("name") in set(names)


def stale_temporaries(folder: str | Path) -> list[Path]:
    """Temporary files left in ``folder`` (recursively) by writers that were killed."""
    return sorted(p for p in Path(folder).rglob(f".*{TEMP_SUFFIX}") if p.is_file())


def check_dir_creatable(path: str | Path) -> Path:
    """Check before any work that folder ``path`` is writable or can be created.

    Creates nothing. Raises :class:`OutputError` saying why not.
    """
    p = check_name_lengths(path, extra=0)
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
    """Write a :class:`~cpg_mj.sim.recording.Recording` (or a mapping of its fields) as npz, atomically."""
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



# --------------------------------------------------------------------------- readers
MAX_INPUT_BYTES = 1 << 20
"""Largest TOML input file read (1 MiB): settings files are a few hundred bytes."""
MAX_JSON_BYTES = 64 << 20
"""Largest JSON file read back (a manifest, a sweep point: kilobytes)."""
MAX_DEPTH = 16
MAX_NESTING = MAX_DEPTH  # alias
"""Deepest nesting of tables and arrays accepted in an input file."""
MAX_ITEMS = 100_000
"""Most values (all levels together) accepted in an input file."""
EXCERPT_CHARS = 80
"""Echoed values in error messages are cut to about this many characters."""

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = EXCERPT_CHARS
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 8
_REPR.maxlevel = 3


def excerpt(value, limit: int = EXCERPT_CHARS) -> str:
    """A short ``repr`` of ``value`` for an error message (at most ~``limit`` characters)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def shorten(message: str, limit: int = 400) -> str:
    """One line of at most ``limit`` characters (whitespace collapsed, the middle cut)."""
    msg = " ".join(str(message).split())
    if len(msg) <= limit:
        return msg
    head = limit * 3 // 4
    return msg[:head] + " ... " + msg[-(limit - head - 5):]


def check_shape(data, what: str, error=CpgMjError, max_depth: int = MAX_DEPTH,
                max_items: int = MAX_ITEMS) -> None:
    """Refuse data nested deeper than ``max_depth`` or holding more than ``max_items`` values.

    Iterative, so that it never recurses however deep ``data`` is.
    """
    stack, items = [(data, 0)], 0
    while stack:
        v, depth = stack.pop()
        if isinstance(v, (dict, list, tuple)):
            if depth >= max_depth:
                raise error(f"{what}: nested more than {max_depth} levels deep")
            children = v.values() if isinstance(v, dict) else v
            items += len(children)
            if items > max_items:
                raise error(f"{what}: more than {max_items} values; this is not a settings file")
            stack.extend((c, depth + 1) for c in children)


def _read_bytes(path: Path, what: str, error, limit: int) -> bytes:
    """At most ``limit`` bytes of a regular file (after symlinks); a FIFO, a device or a
    socket is refused at once (opened non-blocking, so a FIFO never hangs the open)."""
    if "\0" in str(path):
        raise error(f"{what}: the path contains a NUL character")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{what}: cannot read it (file not found)") from None
    except (OSError, ValueError) as e:
        raise error(f"{what}: cannot read it ({getattr(e, 'strerror', None) or e})") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{what}: cannot read it (Is a directory)")
        if not stat.S_ISREG(mode):
            raise error(f"{what}: cannot read it (not a regular file: a device, FIFO or socket)")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(limit + 1)
    except OSError as e:
        raise error(f"{what}: cannot read it ({e.strerror or e})") from None
    finally:
        os.close(fd)
    if len(raw) > limit:
        raise error(f"{what}: larger than {limit} bytes; this is not a settings file")
    return raw


def read_toml(path: str | Path, what: str, error=CpgMjError) -> dict:
    """Read a TOML input file with size, depth and item limits; every problem is one line.

    Args:
        path: the file.
        what: how messages name it, e.g. ``"grid file g.toml"``.
        error: the :class:`CpgMjError` subclass raised.

    Returns:
        The parsed table.

    Raises:
        error: missing or unreadable file, not UTF-8, larger than :data:`MAX_INPUT_BYTES`,
            invalid TOML, nested deeper than :data:`MAX_DEPTH` or more than
            :data:`MAX_ITEMS` values; the message is one short line.
    """
    return loads_toml(_read_bytes(Path(path), what, error, MAX_INPUT_BYTES), what, error)[0]


def read_input_bytes(path: str | Path, what: str, error=CpgMjError, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file: a regular file of at most ``limit`` bytes (one-line errors)."""
    return _read_bytes(Path(path), what, error, limit)


def read_toml_text(path: str | Path, what: str, error=CpgMjError) -> tuple[dict, str]:
    """:func:`read_toml`, also returning the file's text."""
    return loads_toml(_read_bytes(Path(path), what, error, MAX_INPUT_BYTES), what, error)


def loads_toml(raw: bytes, what: str, error=CpgMjError) -> tuple[dict, str]:
    """Parse TOML bytes as :func:`read_toml` does; returns ``(table, text)``."""
    if len(raw) > MAX_INPUT_BYTES:
        raise error(f"{what}: larger than {MAX_INPUT_BYTES} bytes; this is not a settings file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{what}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    _check_brackets(text, what, error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what}: not valid TOML syntax (invalid TOML: {shorten(e, 160)})") from None
    except RecursionError:
        raise error(f"{what}: nested more than {MAX_DEPTH} levels deep") from None
    check_shape(data, what, error)
    return data, text


def _check_brackets(text: str, what: str, error) -> None:
    """Refuse deep ``[``/``{`` nesting before the (recursive) parser sees it.

    Counts brackets outside strings and comments; a bracket inside a string is never
    counted, so a valid file is never refused, and the parser checks the rest.
    """
    depth, i, n = 0, 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if ch in "\"'":
            q3 = text.startswith(ch * 3, i)
            end = ch * 3 if q3 else ch
            j = i + len(end)
            while j < n:
                if ch == '"' and text[j] == "\\":
                    j += 2
                    continue
                if text.startswith(end, j):
                    break
                if not q3 and text[j] == "\n":
                    break
                j += 1
            i = j + len(end)
            continue
        if ch in "[{":
            depth += 1
            if depth > MAX_DEPTH + 2:
                raise error(f"{what}: nested more than {MAX_DEPTH} levels deep")
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1


def read_json(path: str | Path, what: str, error=CpgMjError):
    """Read a JSON file this package wrote, with size and depth limits; one-line errors."""
    raw = _read_bytes(Path(path), what, error, MAX_JSON_BYTES)
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise error(f"{what}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise error(f"{what}: not valid JSON ({shorten(e, 160)})") from None
    except RecursionError:
        raise error(f"{what}: nested more than {MAX_DEPTH} levels deep") from None
    check_shape(data, what, error, max_depth=64, max_items=10**7)
    return data
