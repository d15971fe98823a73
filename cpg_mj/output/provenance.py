"""What a result depends on, recorded beside it: versions, commit, configuration, models.

``manifest.json`` of a run folder and the point hash of a sweep are built from these, so
a result can be told apart from one made with other code, parameters or robot files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import subprocess
from pathlib import Path

import mujoco
import numpy as np

from cpg_mj.robots.registry import get_robot, robot_provenance
from cpg_mj.util.io import json_safe
from cpg_mj.util.version import VERSION as __version__


def versions() -> dict:
    """Versions of cpg_mj, MuJoCo, numpy and Python."""
    return {"cpg_mj": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def git_commit() -> str | None:
    """The commit of the cpg_mj source tree, or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def config_dict(cfg) -> dict:
    """The configuration as plain JSON data (an EvalConfig: every field, nested; the robot
    by name, modes as name and flat matrix)."""
    sim = dataclasses.asdict(dataclasses.replace(cfg.sim, robot="")) if hasattr(cfg, "sim") else {}
    if hasattr(cfg, "sim"):
        sim["robot"] = cfg.sim.robot_name
        d = {"sim": sim, "seeds": cfg.seeds, "weights": cfg.weights.as_dict(), "settle_s": cfg.settle_s,
             "modes": [{"name": m.name, "c": list(m.flat)} for m in cfg.modes]}
    else:  # a SimConfig alone
        d = dataclasses.asdict(dataclasses.replace(cfg, robot=""))
        d["robot"] = cfg.robot_name
    return json_safe(d)


def config_hash(cfg) -> str:
    """SHA-256 of :func:`config_dict` (keys sorted): equal configurations, equal hashes."""
    return hashlib.sha256(json.dumps(config_dict(cfg), sort_keys=True).encode()).hexdigest()


def model_hashes(robot) -> dict:
    """SHA-256 of the robot's description file and of every model file it loads, and the
    derived spec (gains, signs, keyframe): :func:`cpg_mj.robots.registry.robot_provenance`.

    Args:
        robot: a registry name, a description path or a RobotSpec.
    """
    return robot_provenance(get_robot(robot))
