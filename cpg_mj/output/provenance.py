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

from cpg_mj.robots.registry import robot_identity, robot_provenance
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


def _sim_dict(sim) -> dict:
    """A SimConfig as plain data, the robot by content (:func:`robot_identity`)."""
    d = {}
    for f in dataclasses.fields(sim):
        v = getattr(sim, f.name)
        d[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) and f.name != "robot" else v
    d["robot"] = robot_identity(sim.robot)
    return d


def config_dict(cfg) -> dict:
    """The configuration as plain JSON data (an EvalConfig: every field, nested; modes as
    name and flat matrix). The robot is given by content: its name and the hashes of its
    description, model files and compiled model (:func:`cpg_mj.robots.registry.robot_identity`),
    so equal configurations give equal data in every process."""
    if hasattr(cfg, "sim"):
        d = {"sim": _sim_dict(cfg.sim), "seeds": cfg.seeds, "weights": cfg.weights.as_dict(),
             "settle_s": cfg.settle_s, "modes": [{"name": m.name, "c": list(m.flat)} for m in cfg.modes]}
    else:  # a SimConfig alone
        d = _sim_dict(cfg)
    return json_safe(d)


def config_hash(cfg) -> str:
    """SHA-256 of :func:`config_dict` (keys sorted): equal configurations, equal hashes."""
    return hashlib.sha256(json.dumps(config_dict(cfg), sort_keys=True).encode()).hexdigest()


def model_hashes(robot) -> dict:
    """SHA-256 of the robot's description file and of every model file it loads, and the
    derived spec (gains, signs, keyframe): :func:`cpg_mj.robots.registry.robot_provenance`.

    Args:
        robot: the RobotSpec (a configuration's ``sim.robot``).
    """
    return robot_provenance(robot)
