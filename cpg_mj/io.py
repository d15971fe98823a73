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
import json
import os
import tempfile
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


def write_text(path: str | Path, text: str) -> Path:
    """Write text to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented JSON atomically (NaN and inf as null)."""
    return write_text(path, json.dumps(_json_safe(obj), indent=2, allow_nan=False) + "\n")


def _json_safe(obj):
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if np.isfinite(f) else None
    return obj
