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

from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.robots.registry import get_robot, robot_provenance
from cpg_mj.robots.spec import RobotSpec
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


def robot_identity(robot) -> str:
    """The robot's entry in a configuration's dictionary (and so its hash): its name (a
    RobotSpec's ``name``, or the registry name / path given). The one place a robot is
    turned into plain data for :func:`config_dict`."""
    return robot.name if isinstance(robot, RobotSpec) else str(robot)


def plain(obj):
    """A configuration value as plain JSON data: a dataclass as ``{field: value}`` over
    every field (nested), a mode as its name and flat matrix, a robot by
    :func:`robot_identity`, tuples as lists."""
    if isinstance(obj, TransitionMatrix):
        return {"name": obj.name, "c": list(obj.flat)}
    if isinstance(obj, RobotSpec):
        return robot_identity(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: robot_identity(getattr(obj, f.name)) if f.name == "robot" else plain(getattr(obj, f.name))
                for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    return obj


def config_dict(cfg) -> dict:
    """The configuration as plain JSON data: every field of the dataclass (an EvalConfig,
    a SimConfig, a study's configuration), nested, by :func:`plain`; the robot by
    :func:`robot_identity`, modes as name and flat matrix."""
    return json_safe(plain(cfg))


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
