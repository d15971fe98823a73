"""Strict readers of the files ``cpg-mj drive`` takes: a ``transitions.json`` and a
speed table. Every value has the type the writer gives it; anything else (``"safe":
"no"``, ``"blend_cycles": true``, criteria that are not numbers) is refused in one line,
never read as something else."""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.studies.drive import DriveError, SpeedTable
from cpg_mj.util import io


def _transitions(path) -> dict:
    doc = io.read_json(path, f"transitions file {path}", DriveError)
    if not isinstance(doc, dict) or not isinstance(doc.get("pairs"), list):
        raise DriveError(f"transitions file {path}: not a transitions.json (no list of pairs)")
    return doc


def safe_pairs(path, style: str = "instant") -> set:
    """The (from, to) pairs marked safe for ``style`` in a ``transitions.json``."""
    out = set()
    for i, p in enumerate(_transitions(path)["pairs"]):
        where = f"transitions file {path}: pair {i + 1}"
        if not isinstance(p, dict):
            raise DriveError(f"{where} is not an object")
        for k in ("from", "to", "style"):
            if not isinstance(p.get(k), str) or not p[k]:
                raise DriveError(f"{where}: {k} must be a mode name, got {io.excerpt(p.get(k))}")
        for k in ("safe", "control"):
            if not isinstance(p.get(k), bool):
                raise DriveError(f"{where}: {k} must be true or false, got {io.excerpt(p.get(k))}")
        if p["style"] == style and p["safe"] and not p["control"]:
            out.add((p["from"], p["to"]))
    return out


def blend_cycles(path) -> float:
    """The ``settings.blend_cycles`` a ``transitions.json`` was measured with (> 0)."""
    settings = _transitions(path).get("settings")
    blend = settings.get("blend_cycles") if isinstance(settings, dict) else None
    if isinstance(blend, bool) or not isinstance(blend, (int, float)) or not math.isfinite(blend) or not blend > 0:
        raise DriveError(f"transitions file {path} holds no blend_cycles setting (a number > 0), got "
                         f"{io.excerpt(blend)}")
    return float(blend)


def speed_table(path) -> SpeedTable:
    """A speed table file; its criteria must be finite numbers wherever a mode stood."""
    doc = io.read_json(path, f"speed table {path}", DriveError)
    if not isinstance(doc, dict):
        raise DriveError(f"speed table {path}: not a speed table (not an object)")
    table = SpeedTable.from_dict(doc, f"speed table {path}")
    if not np.all(np.isfinite(table.criterion[table.upright])) or not np.any(table.upright):
        raise DriveError(f"speed table {path}: criteria must be finite numbers where a mode stood upright "
                         "(and some mode must stand)")
    return table
