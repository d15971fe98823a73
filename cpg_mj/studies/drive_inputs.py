"""The strict reader of the ``transitions.json`` files ``cpg-mj drive`` takes: every value
has the type the writer gives it; anything else (``"safe": "no"``) is refused in one line,
never read as something else. (:mod:`cpg_mj.studies.drive` calls it with its
``DriveError``.)"""

from __future__ import annotations

from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError


def _transitions(path, error) -> dict:
    doc = io.read_json(path, f"transitions file {path}", error)
    if not isinstance(doc, dict) or not isinstance(doc.get("pairs"), list):
        raise error(f"transitions file {path}: not a transitions.json (no list of pairs)")
    return doc


def safe_pairs(path, style: str = "instant", error=CpgMjError, blend_cycles: float | None = None) -> set:
    """The (from, to) pairs marked safe for ``style`` in a ``transitions.json``; with
    ``blend_cycles``, the file's smoothed style must have blended over that many cycles."""
    doc = _transitions(path, error)
    if blend_cycles is not None:
        settings = doc.get("settings")
        got = settings.get("blend_cycles") if isinstance(settings, dict) else None
        if isinstance(got, bool) or not isinstance(got, (int, float)):
            raise error(f"transitions file {path}: no blend_cycles in its settings")
        if float(got) != blend_cycles:
            raise error(f"transitions file {path} blends its smoothed switches over {float(got):g} gait cycles, "
                        f"the drive over {blend_cycles:g}: set --blend to one of them (0: its instant switches)")
    out = set()
    for i, p in enumerate(doc["pairs"]):
        where = f"transitions file {path}: pair {i + 1}"
        if not isinstance(p, dict):
            raise error(f"{where} is not an object")
        for k in ("from", "to", "style"):
            if not isinstance(p.get(k), str) or not p[k]:
                raise error(f"{where}: {k} must be a mode name, got {io.excerpt(p.get(k))}")
        for k in ("safe", "control"):
            if not isinstance(p.get(k), bool):
                raise error(f"{where}: {k} must be true or false, got {io.excerpt(p.get(k))}")
        if p["style"] == style and p["safe"] and not p["control"]:
            out.add((p["from"], p["to"]))
    return out

