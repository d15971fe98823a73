"""Make a robot's drive data (``cpg_mj/data/drive/<robot>.json``) from stored runs.

    python experiments/drive_data.py --robot quadruped \\
        --matched docs/results/matched-quadruped docs/results/matched-quadruped-fast ... \\
        --transitions docs/results/transitions --scenarios docs/results/scenarios \\
        --out cpg_mj/data/drive/quadruped.json

* ``--matched``: folders of ``cpg-mj evaluate --gaits`` (tuned gaits on fresh seeds), any
  speeds: each mode's CoT(v) curve and gaits;
* ``--transitions``: a ``cpg-mj transitions`` folder: the safe switches and their energy;
* ``--scenarios``: a ``cpg-mj evaluate --scenario all`` folder: each mode's ground limits
  (the push limits, and the rest where no drive study is given);
* ``--study`` (optional): one or more ``experiments/drive_study.py`` folders: the
  switches and the ground measured closed loop with the tuned gaits on real terrain; they
  replace the transitions' switches and the scenarios' slope, friction and rough limits.
  Several folders (runs with ``--only``, ``--ground-speeds``, ``--levels``) are merged into
  one study (:func:`cpg_mj.studies.drive_data.merge_studies`): every level at every speed,
  each cell measured twice the same bit for bit.
* ``--switches`` (optional): a drive study whose switch study replaces those of ``--study``
  (one measured with the drive's blend, ``drive_study.py --only switches --blend``); the
  data keeps the blend its switches were measured with.

Each source's file hash, command and commit (from its manifest) go under ``provenance``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from cpg_mj.robots.registry import get_robot
from cpg_mj.studies.drive_data import (
    DriveData,
    DriveDataError,
    closed_loop_from_study,
    curves_from_matched,
    ground_from_robustness,
    merge_studies,
    study_ground_build,
    study_grounds,
    switches_from_study,
    switches_from_transitions,
    terrain_from_study,
)
from cpg_mj.util import io


def source(folder: Path, name: str) -> tuple[dict, dict]:
    path = folder / name
    if not path.is_file():
        sys.exit(f"drive_data: no {name} in {folder}")
    raw = path.read_bytes()
    man = {}
    if (folder / "manifest.json").is_file():
        man = json.loads((folder / "manifest.json").read_text())
    cmd = man.get("command")
    if isinstance(cmd, list):
        cmd = " ".join(["cpg-mj"] + [str(c) for c in cmd[1:]])
    return json.loads(raw), {"file": str(path), "sha256": hashlib.sha256(raw).hexdigest(), "command": cmd,
                             "git_commit": man.get("git_commit"), "created": man.get("created")}


def robot_sources(folders, name: str, robot: str) -> tuple[list[dict], list[dict]]:
    """:func:`source` of each folder, every one of them of ``robot`` (else exit)."""
    docs, provs = [], []
    for f in folders:
        d, p = source(f, name)
        if d.get("robot") != robot:
            sys.exit(f"drive_data: {f} is for robot {d.get('robot')}, not {robot}")
        docs.append(d)
        provs.append(p)
    return docs, provs


def _partial_study(st: dict) -> str:
    """What a drive study lacks of what the data is made from ('' if nothing): the switch
    study, or a kind of ground (``--only``, ``--levels``)."""
    from cpg_mj.studies.course_study import GROUND_LEVELS

    if "switches" not in st or "ground" not in st:
        return "no switch study" if "switches" not in st else "no ground study"
    grounds = study_grounds(st)
    kinds = set(grounds[0].get("levels", {}))
    missing = [k for k in GROUND_LEVELS if k not in kinds]
    return f"no {', '.join(missing)}" if missing else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--matched", nargs="+", type=Path, required=True)
    ap.add_argument("--transitions", type=Path, default=None)
    ap.add_argument("--scenarios", type=Path, default=None)
    ap.add_argument("--study", nargs="+", type=Path, default=None)
    ap.add_argument("--switches", type=Path, default=None,
                    help="a drive study whose switch study replaces those of --study (e.g. made with another blend)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    robot = get_robot(a.robot)
    prov = {"matched": [], "made_by": "python experiments/drive_data.py " + " ".join(sys.argv[1:])}
    docs, prov["matched"] = robot_sources(a.matched, "matched.json", robot.name)
    curves, _ = curves_from_matched(docs)
    notes = ["CoT curves and gaits: each mode's tuned gait on fresh seeds"]
    switches, terrain, ground, closed = {}, {}, {}, {}
    if a.transitions is not None:
        tr, prov["transitions"] = source(a.transitions, "transitions.json")
        switches = switches_from_transitions(tr)
        notes.append(f"switches: cpg-mj transitions (the shared leg mapping at {tr['sim']['frequency_hz']:g} Hz)")
    if a.scenarios is not None:
        rb, prov["scenarios"] = source(a.scenarios, "robustness.json")
        ground = ground_from_robustness(rb)
        notes.append(f"push limits{'' if a.study else ' and ground limits'}: the scenario suite (the shared leg "
                     "mapping)")
    else:
        notes.append("no push limits: a segment with a push is safe for no mode")
    if a.switches is not None and a.study is None:
        sys.exit("drive_data: --switches replaces the switch study of --study: give --study too")
    if a.study is not None:
        studies, prov["study"] = robot_sources(a.study, "drive_study.json", robot.name)
        if a.switches is not None:
            (sw,), (prov["switches"],) = robot_sources([a.switches], "drive_study.json", robot.name)
            if "switches" not in sw:
                sys.exit(f"drive_data: {a.switches} has no switch study")
            studies = [{k: v for k, v in d.items() if k != "switches"} for d in studies]
            studies.append({k: v for k, v in sw.items() if k != "ground"})
        try:
            st = merge_studies(studies)
        except DriveDataError as e:
            sys.exit(f"drive_data: {e}")
        partial = _partial_study(st)
        if partial:
            where = a.study[0] if len(a.study) == 1 else "the drive studies given"
            sys.exit(f"drive_data: {where} is a partial drive study ({partial}): the data needs the whole study")
        switches, terrain = switches_from_study(st, list(curves)), terrain_from_study(st)
        closed = closed_loop_from_study(st)
        notes.append("switches, the ground (slopes, friction, rough) and each mode's closed-loop energy on flat "
                     "ground: the drive study, with each mode's tuned gait and the drive's loops on real terrain "
                     "(replacing the transitions' and the scenarios')")
    blend = float(st["switches"].get("blend_cycles", 0.0)) if a.study is not None else 0.0
    if a.switches is not None:
        notes.append(f"switches: the switch study of --switches, blended over {blend:g} gait cycles (replacing "
                     "those of the drive studies)")
    if a.study is None and a.transitions is None:
        notes.append("no switches measured: no switch is safe (curves only, e.g. to run the drive study)")
    prov["notes"] = "; ".join(notes)
    mass = float(np.sum(robot.load_model().body_mass))
    build = study_ground_build(st) if a.study is not None else "boxes"
    data = DriveData(robot.name, mass, curves, switches, ground, prov, terrain, closed, build, blend)
    io.write_json(a.out, data.to_dict())
    for m, c in curves.items():
        r = c.range
        print(f"{m:7s} reaches {'-' if r is None else f'{r[0]:.2f}-{r[1]:.2f} m/s'}  "
              f"eligible at {[float(v) for v in c.speeds[c.eligible]]}")
    print(f"{len(data.safe)} safe switches; wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
