"""The robot registry: every robot is a description file; a name is resolved here, once,
to a :class:`~cpg_mj.robots.spec.RobotSpec`, which is what the rest of the package receives.

Registered names are the description files in ``assets/robots/`` (:data:`REGISTRY`). A
robot from any other description is reached by its file, never by its name: the
configurations carry the spec itself (which pickles with its compiled model and its MJCF,
:attr:`~cpg_mj.robots.spec.RobotSpec.mjcf`), so no consumer, Dask worker or video worker
looks a robot up again.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from cpg_mj.robots import derive as derivation
from cpg_mj.robots.derive import captured_mujoco_warnings, model_servos, model_sha256
from cpg_mj.robots.description import description_error, model_problem, parse_description
from cpg_mj.robots.mjcf import file_label, model_files, sha256
from cpg_mj.robots.spec import ASSETS, RobotSpec
from cpg_mj.util.errors import ModelError
from cpg_mj.util.io import loads_toml, read_input_bytes

ROBOT_FILES = ASSETS / "robots"


REGISTRY = {
    "quadruped": "quadruped.toml",
    "dmc-quadruped": "dmc-quadruped.toml",
    "go1": "go1.toml",
    "go2": "go2.toml",
    "mini-cheetah": "mini-cheetah.toml",
    "spot": "spot.toml",
}
"""Registry name -> description file in :data:`ROBOT_FILES`."""

_LOADED: dict[tuple, Any] = {}
"""(resolved path, description sha256) -> (RobotSpec, model file stamps): a memo of the
derivation, keyed by the file's content and checked against the model files; nothing
depends on it but the time a second derivation would take."""


def forget_derivations() -> None:
    """Empty the memo of :func:`load_description` (the next load derives again)."""
    _LOADED.clear()


# ------------------------------------------------------------------------ the derivation
def load_description(path) -> RobotSpec:  # noqa: F821 - forward reference
    """The :class:`~cpg_mj.robots.spec.RobotSpec` described by a description file.

    Derived once per process and file content (memoised by path and SHA-256).

    Raises:
        ModelError: one line naming the file and the element: a missing or malformed
            file, an unknown key, a missing element (listing the valid names), a joint
            that is not a hinge, an actuator that is neither a torque motor nor a
            position servo, a servo to add with no torque limit, a foot not below its
            knee, a neutral pose that does not stand.
    """
    p = Path(path)
    where = f"robot description {p}"
    if "\0" in str(path):
        raise description_error(where.replace("\0", "\\0"), "the path contains a NUL character")
    raw = read_input_bytes(p, where, ModelError, MAX_DESCRIPTION_BYTES)
    key = (str(p.resolve()), sha256(raw))
    hit = _LOADED.get(key)
    if hit is not None and _files_unchanged(hit[1]):
        return hit[0]
    data = loads_toml(raw, where, ModelError)[0]
    d = parse_description(data, where)
    _check_name_free(d["name"], p, where)
    with captured_mujoco_warnings():
        robot = derivation.derive(d, p, raw, where)
    _LOADED[key] = (robot, _file_stamps(robot.provenance.get("model_file_paths", ())))
    return robot


MAX_DESCRIPTION_BYTES = 1 << 20
"""Largest description file read (1 MiB; the shipped ones are a few kB)."""


def _file_stamps(paths) -> tuple:
    return tuple((str(f), _stat(f), _hash_or_none(f)) for f in paths)


def _stat(f) -> tuple | None:
    try:
        st = Path(f).stat()
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


def _hash_or_none(f) -> str | None:
    try:
        return sha256(Path(f).read_bytes())
    except OSError:
        return None


def _files_unchanged(stamps) -> bool:
    """Whether every model file a cached robot was derived from still has its hash (the
    hash is computed again only for a file whose size or time changed)."""
    return all(_stat(f) == st or _hash_or_none(f) == h for f, st, h in stamps)


def _check_name_free(name: str, p: Path, where: str) -> None:
    """Refuse a description that takes a registered robot's name (names are not looked up
    otherwise: a robot from a file is reached through its file)."""
    if name in REGISTRY and (ROBOT_FILES / REGISTRY[name]).resolve() != p.resolve():
        raise description_error(where, f"robot name {name!r} is a registered robot's name; "
                                "give this description another name")


def model_status(name: str) -> str | None:
    """Whether a registered robot's model file is present, without deriving the robot:
    ``None`` if it is, else the one-line reason (with the install command, for a model
    from a known Python package)."""
    path = ROBOT_FILES / REGISTRY[name]
    try:
        data = loads_toml(read_input_bytes(path, str(path), ModelError, MAX_DESCRIPTION_BYTES), str(path), ModelError)[0]
    except ModelError:
        return None  # a broken file is reported by its derivation
    ref = data.get("model") if isinstance(data, dict) else None
    return model_problem(ref, path.parent) if isinstance(ref, str) else None


# ------------------------------------------------------------------------- provenance
def robot_provenance(robot) -> dict:
    """What a run on this robot depends on: file hashes and the derived spec.

    Returns:
        ``{"files": {"description": {path: sha256}, "model": {path: sha256, ...}},
        "derived": {signs, gains, keyframe, heights, compiled model sha256}}`` for a
        described robot; for a Python :class:`RobotSpec`: the hashes of its MJCF file and
        the files it loads, or, for a builder, the builder's name and its compiled
        model's hash, plus the spec's own fields.
    """
    if robot.provenance is not None:
        return {k: json.loads(json.dumps(robot.provenance[k])) for k in ("files", "derived")}
    model = robot.load_model()
    files = {}
    if robot.builder is None and robot.xml_path is not None:
        p = Path(robot.xml_path)
        try:
            spec = mujoco.MjSpec.from_file(str(p))
            files = {file_label(f, p): sha256(f.read_bytes()) for f in model_files(spec, p)}
        except ValueError:
            files = {p.name: sha256(p.read_bytes())}
    fields = {f.name: getattr(robot, f.name) for f in dataclasses.fields(robot)
              if f.name not in ("builder", "compiled", "provenance", "_layout", "mapping")}
    derived = json.loads(json.dumps(fields, default=str))
    derived["builder"] = robot.source if robot.builder is not None else None
    derived["compiled_model_sha256"] = model_sha256(model)
    return {"files": {"model": files}, "derived": derived}


def robot_fingerprint(robot) -> dict:
    """The robot of a configuration by content, for its hash: the name, the hashes of its
    description and model files and of its compiled model. Equal in every process for
    the same files (a spec's Python identity plays no part)."""
    prov = robot_provenance(robot)
    return {"name": robot.name, "files": prov["files"],
            "compiled_model_sha256": prov["derived"].get("compiled_model_sha256")}


def describe_robot(robot) -> dict:
    """A summary row for ``cpg-mj robots``: mass, heights, gains, origin."""
    model = robot.load_model()
    prov = robot_provenance(robot)
    servos = prov["derived"].get("servos")
    if servos is None:
        servos = model_servos(robot, model)
    def rng(role, key):
        v = [s[key] for s in servos if s["role"] == role and s[key] == s[key]]
        return (min(v), max(v)) if v else None
    return {
        "name": robot.name, "mass_kg": float(np.sum(model.body_mass)),
        "standing_height_m": robot.standing_height, "hip_height_m": robot.hip_height,
        "hip_hz": rng("hip", "natural_hz"), "knee_hz": rng("knee", "natural_hz"),
        "hip_zeta": rng("hip", "damping_ratio"), "knee_zeta": rng("knee", "damping_ratio"),
        "servos": sorted({s["source"] for s in servos}),
        "origin": robot.origin or robot.source,
        "description": str(robot.description) if robot.description else None,
    }


# ------------------------------------------------------------------------ acceptance
MAX_PHASE_ERROR = 0.1
"""The acceptance's bound on every mode's hip phase error (cycles)."""
MIN_FORWARD_MODES = 6
"""The acceptance: at least this many of the 8 modes move forward."""


def acceptance(result) -> dict:
    """A described robot's acceptance criteria on an evaluation's
    :class:`~cpg_mj.selection.evaluation.Results`.

    A run is upright when it did not fall (min torso_up >= 0.7, torso height >= half the
    standing height: :func:`cpg_mj.metrics.measures.detect_fall`) and no MuJoCo warning or other
    failure stopped it. A mode moves forward when it is advancing
    (:attr:`cpg_mj.metrics.measures.Metrics.advancing`) in every seed.

    Returns:
        ``{"all_upright", "failures", "forward_modes", "n_forward", "max_phase_error",
        "phase_ok", "ok"}``.
    """
    failures, forward, worst = [], [], 0.0
    modes = [m.name for m in result.modes]
    for name in modes:
        adv = True
        for seed, met in result.metrics[name].items():
            rec = result.recordings[name][seed]
            if not met.upright or rec["failure"]:
                failures.append(f"{name} seed {seed}: {met.fall_reason or rec['failure']}")
            adv = adv and bool(met.advancing)
            worst = max(worst, float(met.phase_error_cycles))
        if adv:
            forward.append(name)
    out = {"all_upright": not failures, "failures": failures, "forward_modes": forward,
           "n_forward": len(forward), "max_phase_error": worst,
           "phase_ok": worst <= MAX_PHASE_ERROR}
    out["ok"] = out["all_upright"] and out["phase_ok"] and len(forward) >= MIN_FORWARD_MODES
    return out


def get_robot(name) -> RobotSpec:
    """A robot from a registry name, a description file's path, or a :class:`RobotSpec`.

    Registry names (:data:`REGISTRY`) are description files in ``assets/robots/``; any
    other description is given by its path. Called once, where a robot enters (the API,
    the command line, a configuration made from a name); everything below receives the
    spec. See :func:`load_description`.

    Raises:
        ModelError: unknown name; the message lists the valid names.
    """
    if isinstance(name, RobotSpec):
        return name
    if isinstance(name, Path) or (isinstance(name, str) and name.endswith(".toml")):
        return load_description(name)
    if isinstance(name, str):
        if name in REGISTRY:
            return load_description(ROBOT_FILES / REGISTRY[name])
    valid = ", ".join(REGISTRY)
    raise ModelError(f"unknown robot {name!r}: use one of {valid}, or a description file (.toml)")
