"""Run folders: the one rule every command that writes a folder follows.

A folder given to ``evaluate``, ``paper``, ``drive`` or ``transitions`` must be new,
empty, or this tool's earlier run of the same command (recognised by its
``manifest.json``). An earlier run is replaced as a whole: exactly the files its manifest
lists are removed, any other file stays and is never listed in the new manifest. While a
run writes, the folder is locked (:class:`RunLock`, ``.cpg-mj.lock``, an exclusive
``flock`` released when the process ends, however it ends): a second run into the same
folder is refused in one line. The manifest is written first with status ``writing`` and
the planned files, last with ``complete`` only when every planned file exists
(``incomplete`` and the ``missing`` ones otherwise).
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import functools
import hashlib
import inspect
import os
from pathlib import Path

from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

MANIFEST = "manifest.json"
TOOL = "cpg-mj"
"""``manifest.json``'s ``tool``: how a run folder of this package is recognised."""
SUBFOLDERS = ("recordings/scenarios", "recordings", "plots", "videos/scenarios", "videos")
LOCK = ".cpg-mj.lock"
"""The lock file of a folder being written (hidden; never listed in a manifest)."""


def _our_manifest(folder: Path) -> dict | None:
    """The folder's manifest if it is one this package wrote (any status), else None."""
    man = folder / MANIFEST
    if not man.is_file() or man.is_symlink():
        return None
    try:
        m = io.read_json(man, f"{man}")
    except CpgMjError:
        return None
    if not isinstance(m, dict):
        return None
    ours = m.get("tool") == TOOL or (isinstance(m.get("files"), dict) and "status" in m)
    return m if ours else None


def run_kind(m: dict) -> str:
    """The command that wrote a manifest of ours (manifests before ``kind``: by their files)."""
    if isinstance(m.get("kind"), str):
        return m["kind"]
    if m.get("command") == "paper":
        return "paper"
    return "evaluate"


def _listed(folder: Path, m: dict) -> list[Path]:
    """The regular files a manifest of ours lists (written or planned), inside ``folder``."""
    names = list(m.get("files") or {}) if isinstance(m.get("files"), dict) else []
    names += [n for n in m.get("planned") or [] if isinstance(n, str)] if isinstance(m.get("planned"), list) else []
    root = folder.resolve()
    out = []
    for n in dict.fromkeys(names):
        if not isinstance(n, str) or not n or Path(n).is_absolute() or ".." in Path(n).parts:
            continue
        p = folder / n
        if p.is_file() and not p.is_symlink() and p.resolve().parent.is_relative_to(root):
            out.append(p)
    return out


def locked(folder: Path) -> bool:
    """Whether a live run holds ``folder``'s lock."""
    path = Path(folder) / LOCK
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing releases a lock we took
    return False


def check_run_dir(out_dir, kind: str | None = None) -> dict | None:
    """Check before any work that ``out_dir`` may hold this run: it does not exist, is
    empty, or is a previous run of this tool (of command ``kind``, when given), whose
    ``manifest.json`` is returned.

    Raises:
        OutputError: a file, an unwritable folder, a folder another run is writing, a
            non-empty folder that is not a previous run, or a previous run of another
            command (a run folder holds exactly one run, never files of another).
    """
    p = io.check_dir_creatable(out_dir)
    if not p.is_dir():
        return None
    if locked(p):
        raise io.OutputError(f"folder {p} is being written by another cpg-mj run; wait for it to end "
                             "or choose another folder")
    return previous_run(p, kind)


def previous_run(p: Path, kind: str | None) -> dict | None:
    if not any((f.is_file() or f.is_symlink()) and f.name != LOCK for f in p.rglob("*")):
        return None  # empty, or only empty folders (what a run that failed at once leaves)
    m = _our_manifest(p)
    if m is None:
        raise io.OutputError(f"folder {p} is not empty and holds no {MANIFEST} of a previous cpg-mj run; "
                             f"a run folder holds exactly one run: choose a new or empty folder")
    if kind is not None and run_kind(m) != kind:
        raise io.OutputError(f"folder {p} holds a previous cpg-mj {run_kind(m)} run, not a {kind} run: "
                             "choose a new or empty folder")
    return m


def replace_previous_run(folder: Path, manifest: dict | None) -> None:
    """Remove exactly the files a previous run's manifest lists (and the manifest)."""
    if manifest is None:
        return
    listed = _listed(folder, manifest)
    for f in listed:
        f.unlink(missing_ok=True)
    (folder / MANIFEST).unlink(missing_ok=True)
    tops = {f.relative_to(folder).parts[0] for f in listed if len(f.relative_to(folder).parts) > 1}
    for sub in list(SUBFOLDERS) + sorted(tops - set(SUBFOLDERS)):  # the old run's folders, now empty
        try:
            (folder / sub).rmdir()
        except OSError:
            pass


class RunLock:
    """An exclusive lock on a run folder for the time a run writes it (``flock`` on
    :data:`LOCK`, so a killed run never leaves the folder locked); a second run is refused."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.fd = None

    def __enter__(self):
        path = self.folder / LOCK
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise io.OutputError(f"cannot lock folder {self.folder}: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise io.OutputError(f"folder {self.folder} is being written by another cpg-mj run; wait for it "
                                 "to end or choose another folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc):
        with contextlib.suppress(OSError):
            (self.folder / LOCK).unlink()
        os.close(self.fd)
        self.fd = None


def file_hashes(out: Path, names=None) -> dict:
    """SHA-256 of the run's files: ``names`` (relative paths) that exist, else every file."""
    h = {}
    paths = sorted(out.rglob("*")) if names is None else [out / n for n in sorted(names)]
    for p in paths:
        if p.is_file() and p.name != MANIFEST and not p.name.startswith("."):
            h[str(p.relative_to(out))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return h


def missing_files(out: Path, planned) -> list[str]:
    """The planned files (relative paths) that are not there."""
    return [n for n in planned if not (Path(out) / n).is_file()]


def completion(out: Path, planned) -> dict:
    """``status`` (``complete`` only when every planned file exists), ``files`` (hashes)
    and, when some are missing, ``missing``."""
    missing = missing_files(out, planned)
    d = {"status": "incomplete" if missing else "complete", "files": file_hashes(out, planned)}
    if missing:
        d["missing"] = missing
    return d


@contextlib.contextmanager
def writing_run(out_dir, kind: str, planned):
    """The run folder of a ``kind`` run, locked while the body writes the ``planned`` files
    (relative paths): checked, the previous run's files removed, a ``writing`` manifest
    first; the caller ends with :func:`finish_run`."""
    check_run_dir(out_dir, kind)
    out = io.ensure_dir(out_dir)
    with RunLock(out):
        old = previous_run(out, kind)  # again under the lock: what is there now
        replace_previous_run(out, old)
        io.write_json(out / MANIFEST, {"tool": TOOL, "kind": kind, "status": "writing", "planned": list(planned)})
        yield out


def finish_run(out: Path, kind: str, planned, **extra) -> dict:
    """Write the final manifest of a :func:`writing_run` (status by :func:`completion`)."""
    m = {"tool": TOOL, "kind": kind, **completion(out, planned),
         "created": datetime.datetime.now().isoformat(timespec="seconds"), **extra}
    io.write_json(out / MANIFEST, io.json_safe(m))
    return m


def run_folder(kind: str, planned):
    """Decorate a writer ``fn(..., out_dir, ...)`` so that it follows the run-folder rule:
    ``planned(*args, **kwargs)`` names the files it writes (relative paths); the folder is
    checked, locked and replaced as in :func:`writing_run`, the manifest written last."""
    def wrap(fn):
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def inner(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            names = list(planned(*args, **kwargs))
            with writing_run(bound.arguments["out_dir"], kind, names) as out:
                result = fn(*args, **kwargs)
                finish_run(out, kind, names)
            return result
        return inner
    return wrap
