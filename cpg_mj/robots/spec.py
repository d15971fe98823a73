"""Robots as data: what the controller needs to know to drive a MuJoCo quadruped.

A :class:`RobotSpec` names, for each leg in the paper's order (CPG1 -> LF, CPG2 -> RF,
CPG3 -> LH, CPG4 -> RH), the actuator that swings the foot fore and aft ("hip") and the
one that shortens the leg to lift the foot ("knee" or "lift"), the signs that turn the
controller's offsets into actuator targets, and the neutral standing posture. The same
controller then drives any model::

    robot = get_robot("quadruped")
    model = robot.load_model()
    data = mujoco.MjData(model)
    robot.reset(model, data)                 # standing pose
    data.ctrl[:] = robot.ctrl(hip_offset, knee_offset)

Offsets are in radians: a positive hip offset swings the foot forward (world +x at the
start, the robot's forward axis), a positive knee offset lifts the foot. ``ctrl`` adds the
neutral posture, applies the per-leg signs and clips to each actuator's ``ctrlrange``.

Two robots are registered (:data:`ROBOTS`):

* ``"quadruped"``: ours, ``assets/quadruped/scene.xml`` (see ``assets/README.md``).
* ``"dmc-quadruped"``: the quadruped of dm_control's suite, read from the installed
  dm-control package (``dm_control/suite/quadruped.xml``, edited as its walk task does:
  floor, no walls, ball, terrain or rangefinders). Its yaw joints are the hips and its
  ``lift`` tendon actuators the knees. It has no keyframe and no touch sensors, so
  :func:`dmc_quadruped_spec` adds one ``<touch>`` per toe site (``touch_front_left``, ...)
  and a ``home`` keyframe, found by letting the robot settle for 2 s from its default pose
  with every actuator at 0 (the neutral posture) and recording the state.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
import math
import pickle
import re
import xml.parsers.expat
from pathlib import Path
from typing import Callable, Sequence

import mujoco
import numpy as np

from cpg_mj.robots.legs import LegMapping
from cpg_mj.robots.motor import MotorModel
from cpg_mj.util.errors import ModelError

LEGS = ("LF", "RF", "LH", "RH")
"""Leg order of every per-leg tuple: CPG1..CPG4 (paper, section 2.3)."""

def _assets_dir() -> Path:
    """The robot models: ``cpg_mj/assets`` of an installed package (the repository's
    top-level ``assets/`` folder, mapped into the package by ``pyproject.toml``)."""
    try:
        pkg = importlib.import_module("cpg_mj.assets")
        for p in getattr(pkg, "__path__", []):
            if (Path(p) / "quadruped" / "scene.xml").is_file():
                return Path(p)
    except ImportError:
        pass
    return Path(__file__).resolve().parents[2] / "assets"  # a source tree not installed


ASSETS = _assets_dir()
"""The ``assets/`` folder of robot models, inside the installed package."""

QUADRUPED_SCENE = ASSETS / "quadruped" / "scene.xml"
"""Our quadruped with floor, lights and sky."""

# dm_control's leg names, in our leg order LF, RF, LH, RH.
_DMC_LEGS = ("front_left", "front_right", "back_left", "back_right")
# Time the dm_control quadruped is left to settle at neutral ctrl to make its keyframe (s).
_DMC_SETTLE_TIME = 2.0
# Half-size of the dm_control quadruped's floor (m).
_DMC_FLOOR_SIZE = 40

MAX_TIMESTEP_S = 0.05
"""Largest physics timestep (s) a robot model may have. MuJoCo compiles any timestep,
even 0 or a negative one, without complaint; 0 never advances time and a negative one runs
backwards. A legged robot's foot contacts and position servos (kp ~100 N m/rad on links
of ~0.1 kg m^2 here, natural periods of a few ms to a few tens of ms) are integrated with
steps of 1-5 ms (ours 2 ms, dm_control's 5 ms); a step above 50 ms is an order of
magnitude beyond anything stable and is certainly a typo (e.g. 0.2 for 0.002)."""


@dataclasses.dataclass(frozen=True)
class RobotLayout:
    """Indices of a :class:`RobotSpec`'s elements in one compiled model.

    Attributes:
        hip_ids, knee_ids: actuator ids per leg, shape (4,).
        hip_qpos, knee_qpos: ``qpos`` addresses of the hip and knee joints, shape (4,).
        torso_id: body id of the torso.
        foot_adr: ``sensordata`` address of each foot touch sensor, shape (4,).
        neutral: the neutral ctrl vector, shape (nu,).
        lo, hi: each actuator's ctrl range, shape (nu,) (``-inf, inf`` if unlimited).
        hip_sign, knee_sign: per-leg signs, shape (4,).
    """

    hip_ids: np.ndarray
    knee_ids: np.ndarray
    hip_qpos: np.ndarray
    knee_qpos: np.ndarray
    torso_id: int
    foot_adr: np.ndarray
    neutral: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    hip_sign: np.ndarray
    knee_sign: np.ndarray

    @property
    def nu(self) -> int:
        """Number of actuators."""
        return self.neutral.shape[0]


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """A quadruped described as data, so that one controller drives any model.

    Per-leg tuples are in the order :data:`LEGS` = LF, RF, LH, RH.

    Attributes:
        name: registry name.
        hip_actuators: actuator swinging each foot fore and aft.
        knee_actuators: actuator shortening each leg (a knee, or a "lift" tendon).
        hip_joints: joint moved by each hip actuator (for reading hip angles).
        knee_joints: joint moved most by each knee actuator (for reading only).
        hip_sign: +1 if increasing the hip ctrl swings the foot forward (+x), else -1.
        knee_sign: sign such that a positive knee offset lifts (shortens) the leg.
        hip_neutral: standing hip ctrl per leg (rad, or the actuator's unit).
        knee_neutral: standing knee ctrl per leg.
        other_neutral: ``(actuator, ctrl)`` of every other actuator (abduction, extend).
        torso_body: the body whose pose is the robot's pose.
        foot_sensors: one ``<touch>`` sensor per foot.
        standing_height: torso height when standing at ``home_key`` (m).
        hip_height: height of the hip joints above the ground when standing (m), the
            leg length of the Froude number ``v^2 / (g h)``.
        home_key: standing keyframe (qpos and ctrl), or ``None``; with ``None``,
            :meth:`reset` sets the neutral ctrl and leaves ``qpos0``.
        camera: a camera that tracks the torso.
        xml_path: MJCF file to load; used when ``builder`` is ``None``.
        builder: function returning an uncompiled :class:`mujoco.MjSpec`, for models made
            in code (dm_control's quadruped).
        forward_axis: the robot's forward direction in world coordinates at the start.
        mapping: the default CPG-to-joint mapping for this robot (the same for every mode).
        compiled: a compiled model to copy at each load (robots from description files,
            :mod:`cpg_mj.robots.describe`); it pickles, so the spec travels to other processes. It
            is used only while ``xml_path`` is ``provenance["model_path"]``: a copy made
            with another ``xml_path`` loads that file.
        description: the description file the spec was derived from, or ``None``.
        origin: where the model comes from, for ``cpg-mj robots``.
        provenance: file hashes and derived values (:func:`cpg_mj.robots.describe.robot_provenance`).
        motor: the actuators' motor model for the electrical energy estimate
            (:class:`cpg_mj.robots.motor.MotorModel`), or ``None`` for
            :data:`cpg_mj.robots.motor.DEFAULT_MOTOR`.
    """

    name: str
    hip_actuators: tuple[str, str, str, str]
    knee_actuators: tuple[str, str, str, str]
    hip_joints: tuple[str, str, str, str]
    knee_joints: tuple[str, str, str, str]
    hip_sign: tuple[float, float, float, float]
    knee_sign: tuple[float, float, float, float]
    hip_neutral: tuple[float, float, float, float]
    knee_neutral: tuple[float, float, float, float]
    other_neutral: tuple[tuple[str, float], ...]
    torso_body: str
    foot_sensors: tuple[str, str, str, str]
    standing_height: float
    hip_height: float
    home_key: str | None = "home"
    camera: str = "track"
    xml_path: Path | None = None
    builder: Callable[[], mujoco.MjSpec] | None = None
    forward_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    mapping: LegMapping = LegMapping()
    compiled: mujoco.MjModel | None = dataclasses.field(default=None, repr=False, compare=False)
    description: Path | None = None
    origin: str = ""
    provenance: dict | None = dataclasses.field(default=None, repr=False, compare=False)
    motor: MotorModel | None = None
    _layout: RobotLayout | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False
    )

    @property
    def source(self) -> str:
        """Where the model comes from, for messages."""
        if self.description is not None:
            return f"{self.description}, model {self.xml_path}"
        if self.builder is not None:
            return f"{_callable_name(self.builder)}()"
        return str(self.xml_path)

    # ----------------------------------------------------------------------------------
    # Loading and checking.

    def load_model(self) -> mujoco.MjModel:
        """Compile the model and check that it has every element this spec names.

        Returns:
            A new compiled model each call.

        Raises:
            ModelError: the file is missing or does not compile, or an element named by
                the spec is missing; the message names the file and the element.
        """
        try:
            if self.compiled is not None and self.xml_path == (self.provenance or {}).get("model_path"):
                model = copy.deepcopy(self.compiled)  # a copy with another xml_path loads that
            elif self.builder is not None:
                if "_built" not in self.__dict__:  # once per spec (and per builder, below)
                    object.__setattr__(self, "_built", _built_model(self.builder))
                model = copy.deepcopy(self.__dict__["_built"])
            elif self.xml_path is not None:
                path = Path(self.xml_path)
                if not path.is_file():
                    raise ModelError(f"robot {self.name!r}: model file {path} does not exist")
                model = mujoco.MjModel.from_xml_path(str(path))
            else:
                raise ModelError(f"robot {self.name!r}: neither xml_path nor builder is set")
        except ValueError as e:
            if isinstance(e, ModelError):
                raise
            text = _one_line(str(e))
            if self.builder is None:
                # MuJoCo's message names neither an included file that fails to parse nor
                # the file of the element it complains about: find them ourselves.
                problem = _xml_problem(Path(self.xml_path))
                if problem:
                    raise ModelError(f"robot {self.name!r}: {problem} (loading {self.source})") from e
                text += _element_location(Path(self.xml_path), text)
            raise ModelError(f"robot {self.name!r}: {self.source} does not compile: {text}") from e
        layout = self.bind(model)
        if self._layout is None:
            object.__setattr__(self, "_layout", layout)
        return model

    def bind(self, model: mujoco.MjModel) -> RobotLayout:
        """Look up this spec's elements in a compiled model.

        Raises:
            ModelError: an element is missing, an actuator is covered twice or not at all,
                a sign is not +-1, or a neutral ctrl lies outside its actuator's range.
        """
        where = f"robot {self.name!r} ({self.source})"
        self._check_model(model, where)

        def ids(kind: int, names: Sequence[str], field: str) -> np.ndarray:
            label = mujoco.mjtObj(kind).name.removeprefix("mjOBJ_").lower()
            out = []
            for i, n in enumerate(names):
                k = mujoco.mj_name2id(model, kind, n)
                if k < 0:
                    raise ModelError(f"{where}: no {label} {n!r} ({field}[{i}])")
                out.append(k)
            return np.asarray(out, dtype=int)

        for field in ("hip_actuators", "knee_actuators", "hip_joints", "knee_joints",
                      "hip_sign", "knee_sign", "hip_neutral", "knee_neutral",
                      "foot_sensors"):
            if len(getattr(self, field)) != 4:
                raise ModelError(f"{where}: {field} needs one entry per leg {LEGS}")
        for field in ("hip_sign", "knee_sign"):
            if any(s not in (-1, 1) for s in getattr(self, field)):
                raise ModelError(f"{where}: {field} entries must be +1 or -1")

        act = mujoco.mjtObj.mjOBJ_ACTUATOR
        hip_ids = ids(act, self.hip_actuators, "hip_actuators")
        knee_ids = ids(act, self.knee_actuators, "knee_actuators")
        for field, names_, a_ids in (("hip_actuators", self.hip_actuators, hip_ids),
                                     ("knee_actuators", self.knee_actuators, knee_ids)):
            for n, a in zip(names_, a_ids):
                kind = _servo_kind(model, int(a))
                if kind == "motor":
                    raise ModelError(
                        f"{where}: actuator {n!r} ({field}) is a torque motor: its ctrl is a torque, "
                        "so the controller's targets in rad would become N m; make it a position "
                        "servo, or describe the robot in a description file (cpg-mj converts motors)")
                if kind != "position":
                    raise ModelError(f"{where}: actuator {n!r} ({field}) is not a position servo "
                                     "(gain fixed, bias -kp q - kv qdot)")

        other_names = [n for n, _ in self.other_neutral]
        other_ids = ids(act, other_names, "other_neutral")
        hip_j = ids(mujoco.mjtObj.mjOBJ_JOINT, self.hip_joints, "hip_joints")
        knee_j = ids(mujoco.mjtObj.mjOBJ_JOINT, self.knee_joints, "knee_joints")
        torso = ids(mujoco.mjtObj.mjOBJ_BODY, [self.torso_body], "torso_body")[0]
        feet = ids(mujoco.mjtObj.mjOBJ_SENSOR, self.foot_sensors, "foot_sensors")
        if self.home_key is not None:
            ids(mujoco.mjtObj.mjOBJ_KEY, [self.home_key], "home_key")
        ids(mujoco.mjtObj.mjOBJ_CAMERA, [self.camera], "camera")
        for i, s in enumerate(feet):
            if model.sensor_type[s] != mujoco.mjtSensor.mjSENS_TOUCH:
                raise ModelError(f"{where}: sensor {self.foot_sensors[i]!r} is not a touch sensor")

        covered = np.concatenate([hip_ids, knee_ids, other_ids])
        if len(set(covered.tolist())) != len(covered):
            raise ModelError(f"{where}: an actuator is named twice by the spec")
        missing = sorted(set(range(model.nu)) - set(covered.tolist()))
        if missing:
            names = ", ".join(model.actuator(i).name for i in missing)
            raise ModelError(f"{where}: no neutral ctrl for actuator(s) {names} (other_neutral)")

        neutral = np.zeros(model.nu)
        neutral[hip_ids] = self.hip_neutral
        neutral[knee_ids] = self.knee_neutral
        neutral[other_ids] = [v for _, v in self.other_neutral]
        limited = model.actuator_ctrllimited.astype(bool)
        lo = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
        hi = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)
        bad = np.flatnonzero((neutral < lo) | (neutral > hi))
        if bad.size:
            i = bad[0]
            raise ModelError(
                f"{where}: neutral ctrl {neutral[i]:g} of actuator {model.actuator(i).name!r} "
                f"is outside its ctrlrange [{lo[i]:g}, {hi[i]:g}]"
            )
        return RobotLayout(
            hip_ids=hip_ids,
            knee_ids=knee_ids,
            hip_qpos=model.jnt_qposadr[hip_j].copy(),
            knee_qpos=model.jnt_qposadr[knee_j].copy(),
            torso_id=int(torso),
            foot_adr=model.sensor_adr[feet].copy(),
            neutral=neutral,
            lo=lo,
            hi=hi,
            hip_sign=np.asarray(self.hip_sign, dtype=float),
            knee_sign=np.asarray(self.knee_sign, dtype=float),
        )

    def _check_model(self, model: mujoco.MjModel, where: str) -> None:
        """Refuse what MuJoCo compiles without complaint but cannot be meant.

        A timestep that is not finite, <= 0 or above :data:`MAX_TIMESTEP_S`, and an
        inverted range (lo > hi) of a joint or tendon, or of an actuator's ctrlrange,
        forcerange or actrange. MuJoCo compiles an inverted range and, with
        ``autolimits`` (the default), silently marks the element as unlimited: the limit
        the file asks for is dropped.
        """
        xml = Path(self.xml_path) if self.builder is None and self.xml_path is not None else None
        ts = float(model.opt.timestep)
        if not (math.isfinite(ts) and 0 < ts <= MAX_TIMESTEP_S):
            why = ("must be > 0" if not (ts > 0) else
                   "must be finite" if not math.isfinite(ts) else
                   f"is far too large for a legged robot (max {MAX_TIMESTEP_S:g} s)")
            at = _attribute_location(xml, "option", "timestep") if xml else ""
            raise ModelError(f"{where}: option timestep {ts:g} s {why}{at}")
        obj = mujoco.mjtObj
        checks = (
            ("joint", "range", obj.mjOBJ_JOINT, model.jnt_limited, model.jnt_range),
            ("tendon", "range", obj.mjOBJ_TENDON, model.tendon_limited, model.tendon_range),
            ("actuator", "ctrlrange", obj.mjOBJ_ACTUATOR, model.actuator_ctrllimited,
             model.actuator_ctrlrange),
            ("actuator", "forcerange", obj.mjOBJ_ACTUATOR, model.actuator_forcelimited,
             model.actuator_forcerange),
            ("actuator", "actrange", obj.mjOBJ_ACTUATOR, model.actuator_actlimited,
             model.actuator_actrange),
        )
        for kind, attr, objtype, _limited, rng in checks:
            bad = np.flatnonzero(rng[:, 0] > rng[:, 1])  # limited or not: autolimits drops it
            if bad.size:
                i = int(bad[0])
                name = mujoco.mj_id2name(model, objtype, i)
                label = f"{kind} {name!r}" if name else f"{kind} {i} (unnamed)"
                lo, hi = rng[i]
                at = _range_location(xml, kind, attr) if xml else ""
                raise ModelError(
                    f"{where}: {label} has an inverted {attr} [{lo:g}, {hi:g}] (lo > hi){at}"
                )

    @property
    def layout(self) -> RobotLayout:
        """Element indices in this spec's own model (compiled once, on first use)."""
        if self._layout is None:
            self.load_model()
        return self._layout

    # ----------------------------------------------------------------------------------
    # Control.

    def ctrl(self, hip_offset, knee_offset) -> np.ndarray:
        """Full ctrl vectors from per-leg offsets.

        Args:
            hip_offset: array (..., 4), rad; positive swings the foot forward.
            knee_offset: array (..., 4), rad; positive lifts the foot. Broadcast against
                ``hip_offset``.

        Returns:
            Array (..., nu): neutral posture plus signed offsets, clipped to ctrlrange.
        """
        lay = self.layout
        hip = np.asarray(hip_offset, dtype=float)
        knee = np.asarray(knee_offset, dtype=float)
        if hip.shape[-1:] != (4,) or knee.shape[-1:] != (4,):
            raise ValueError(
                f"offsets must have shape (..., 4), got {hip.shape} and {knee.shape}"
            )
        hip, knee = np.broadcast_arrays(hip, knee)
        out = np.broadcast_to(lay.neutral, hip.shape[:-1] + (lay.nu,)).copy()
        out[..., lay.hip_ids] += lay.hip_sign * hip
        out[..., lay.knee_ids] += lay.knee_sign * knee
        return np.clip(out, lay.lo, lay.hi)

    def neutral_ctrl(self) -> np.ndarray:
        """The standing ctrl vector, shape (nu,)."""
        return self.layout.neutral.copy()

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Put ``data`` in the standing pose: the home keyframe, or qpos0 and neutral ctrl."""
        if self.home_key is not None:
            mujoco.mj_resetDataKeyframe(model, data, model.key(self.home_key).id)
        else:
            mujoco.mj_resetData(model, data)
            data.ctrl[:] = self.neutral_ctrl()
        mujoco.mj_forward(model, data)

    # ----------------------------------------------------------------------------------
    # Thin readers of physical quantities (named after the elements they read).

    def torso_upright(self, data: mujoco.MjData) -> float:
        """Torso z-axis dotted with world z (1 upright, 0 on its side, -1 upside-down)."""
        return float(torso_up_from_quat(data.xquat[self.layout.torso_id]))

    def torso_height(self, data: mujoco.MjData) -> float:
        """Torso z in the world (m)."""
        return float(data.xpos[self.layout.torso_id, 2])

    def foot_contacts(self, data: mujoco.MjData) -> np.ndarray:
        """Touch sensor reading of each foot (N), shape (4,)."""
        return data.sensordata[self.layout.foot_adr].copy()

    def hip_angles(self, data: mujoco.MjData) -> np.ndarray:
        """Signed hip angles relative to neutral, positive = foot forward (rad), shape (4,)."""
        return self.hip_angles_from_qpos(data.qpos)

    def hip_angles_from_qpos(self, qpos) -> np.ndarray:
        """Hip angles of ``qpos`` arrays (..., nq): ``sign * (q_hip - hip_neutral)``, rad,
        positive = foot forward, shape (..., 4). The one place this formula lives."""
        lay = self.layout
        return lay.hip_sign * (np.asarray(qpos)[..., lay.hip_qpos] - np.asarray(self.hip_neutral))


def torso_up_from_quat(quat) -> np.ndarray:
    """Torso z-axis . world z from world-frame quaternions (w, x, y, z), shape (...,):
    ``1 - 2 (x^2 + y^2)``, the (2, 2) entry of the rotation matrix. The one place this
    formula lives (recordings, readers and tests use it)."""
    q = np.asarray(quat)
    return 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)


# --------------------------------------------------------------------------------------
# Locating problems in MJCF files (MuJoCo's messages often name neither file nor line).


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


class _XmlProblem(Exception):
    """A file of a model cannot be read, does not parse, or includes a missing file."""


def _scan_mjcf(path: Path, main_dir: Path | None = None, chain: tuple = ()) -> list:
    """Every element of an MJCF file and the files it includes, in document order.

    Returns ``(file, line, tag, attrs)`` tuples. Includes are resolved against the
    including file's folder, then the main file's (as MuJoCo does).

    Raises:
        _XmlProblem: a file is missing or unreadable, is not well-formed XML, or the
            includes loop; the message names the file and the line.
    """
    main_dir = path.parent if main_dir is None else main_dir
    try:
        data = path.read_bytes()
    except OSError as e:
        raise _XmlProblem(f"cannot read {path}: {e.strerror or e}") from None
    parser = xml.parsers.expat.ParserCreate()
    found = []

    def start(tag, attrs):
        found.append((path, parser.CurrentLineNumber, tag, attrs))

    parser.StartElementHandler = start
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise _XmlProblem(
            f"{path} is not well-formed XML: {xml.parsers.expat.ErrorString(e.code)} "
            f"at line {e.lineno}, column {e.offset + 1}"
        ) from None
    out = []
    for el in found:
        out.append(el)
        _, line, tag, attrs = el
        if tag != "include":
            continue
        name = attrs.get("file")
        if not name:
            raise _XmlProblem(f"{path} line {line}: <include> has no file attribute")
        candidates = [path.parent / name, main_dir / name]
        target = next((c for c in candidates if c.is_file()), None)
        if target is None:
            raise _XmlProblem(
                f"{path} line {line}: included file {name!r} does not exist "
                f"(looked for {candidates[0]})"
            )
        if target.resolve() in chain or target.resolve() == path.resolve():
            raise _XmlProblem(f"{path} line {line}: {name!r} includes itself")
        out.extend(_scan_mjcf(target, main_dir, chain + (path.resolve(),)))
    return out


def _xml_problem(path: Path) -> str | None:
    """A one-line description of a parse error or missing include, or None."""
    try:
        _scan_mjcf(path)
    except _XmlProblem as e:
        return str(e)
    return None


def _safe_scan(path: Path | None) -> list:
    if path is None:
        return []
    try:
        return _scan_mjcf(path)
    except _XmlProblem:
        return []


def _element_location(path: Path, message: str) -> str:
    """`` (actuator 'knee_RH' is at robot.xml line 231)`` for MuJoCo's "Element name 'x'"."""
    m = re.search(r"Element name '([^']+)'", message)
    if not m:
        return ""
    name = m.group(1)
    kind = re.search(r"\b(actuator|joint|body|geom|site|sensor|tendon|camera|light|equality)\b", message)
    tags = ({"actuator": _ACTUATOR_TAGS, "tendon": {"spatial", "fixed"}}.get(kind.group(1), {kind.group(1)})
            if kind else set())
    elements = _safe_scan(path)
    for file, line, tag, attrs in elements:
        if attrs.get("name") == name and tag in tags:
            return f" ({tag} {name!r} is at {file} line {line})"
    for file, line, tag, attrs in elements:
        if attrs.get("name") == name:
            return f" ({tag} {name!r} is at {file} line {line})"
    return ""


def _attribute_location(path: Path, tag: str, attr: str) -> str:
    """`` (set at FILE line N)`` for the last ``<tag attr=...>`` of the model, or ''."""
    hits = [(f, ln) for f, ln, t, a in _safe_scan(path) if t == tag and attr in a]
    return f" (set at {hits[-1][0]} line {hits[-1][1]})" if hits else ""


_ACTUATOR_TAGS = {"general", "motor", "position", "velocity", "intvelocity", "damper",
                  "cylinder", "muscle", "adhesion", "plugin", "dcmotor"}


def _range_location(path: Path, kind: str, attr: str) -> str:
    """`` (set at FILE line N)`` for the first inverted ``attr="lo hi"`` of this kind."""
    tags = _ACTUATOR_TAGS if kind == "actuator" else {kind, "spatial", "fixed"} if kind == "tendon" else {kind}
    for file, line, tag, attrs in _safe_scan(path):
        if tag in tags and attr in attrs:
            try:
                lo, hi = (float(v) for v in attrs[attr].split())
            except ValueError:
                continue
            if lo > hi:
                return f" (set at {file} line {line})"
    return ""


# --------------------------------------------------------------------------------------
# The two robots.


def _callable_name(fn) -> str:
    """``module.name`` of a function, also through :func:`functools.partial`."""
    inner = getattr(fn, "func", fn)
    name = f"{getattr(inner, '__module__', '?')}.{getattr(inner, '__qualname__', repr(inner))}"
    if inner is not fn:
        args = [repr(a) for a in getattr(fn, "args", ())]
        args += [f"{k}={v!r}" for k, v in getattr(fn, "keywords", {}).items()]
        name = f"partial({name}, {', '.join(args)})" if args else name
    return name


_BUILT: dict = {}


def _built_model(builder) -> mujoco.MjModel:
    """The compiled model of a builder, made once per process and copied at each load."""
    try:
        key = pickle.dumps(builder)
    except Exception:  # noqa: BLE001 - an unpicklable builder is cached by identity
        key = id(builder)
    if key not in _BUILT:
        _BUILT[key] = builder().compile()
    return copy.deepcopy(_BUILT[key])


def _servo_kind(model: mujoco.MjModel, a: int) -> str:
    from cpg_mj.robots.describe import actuator_kind

    return actuator_kind(model, a)


def _leg_names(fmt: str) -> tuple[str, str, str, str]:
    return tuple(fmt.format(leg) for leg in LEGS)


QUADRUPED = RobotSpec(
    name="quadruped",
    hip_actuators=_leg_names("hip_{}"),
    knee_actuators=_leg_names("knee_{}"),
    hip_joints=_leg_names("hip_{}"),
    knee_joints=_leg_names("knee_{}"),
    # Go1 axes: +hip angle swings the foot backward; a more negative knee folds the leg.
    hip_sign=(-1.0, -1.0, -1.0, -1.0),
    knee_sign=(-1.0, -1.0, -1.0, -1.0),
    hip_neutral=(0.9, 0.9, 0.9, 0.9),
    knee_neutral=(-1.8, -1.8, -1.8, -1.8),
    other_neutral=tuple((f"abduction_{leg}", 0.0) for leg in LEGS),
    torso_body="torso",
    foot_sensors=_leg_names("touch_{}"),
    standing_height=0.2763,
    hip_height=0.279,
    home_key="home",
    camera="track",
    xml_path=QUADRUPED_SCENE,
)
"""Our Go1-sized quadruped (``assets/quadruped``)."""


def dmc_suite_dir() -> Path:
    """The ``suite`` folder of the installed dm-control package (found without importing it)."""
    found = importlib.util.find_spec("dm_control")
    if found is None or not found.submodule_search_locations:
        raise ModelError("dm-control is not installed: the dmc-quadruped robot needs it")
    return Path(list(found.submodule_search_locations)[0]) / "suite"


def dmc_quadruped_spec(path: Path | None = None) -> mujoco.MjSpec:
    """dm_control's suite quadruped as an :class:`mujoco.MjSpec`, ready for cpg-mj.

    Read from ``dm_control/suite/quadruped.xml`` of the installed package and edited the
    way ``dm_control.suite.quadruped.make_model`` does for its walk task: walls, ball,
    target, terrain and rangefinders removed, floor half-size ``_DMC_FLOOR_SIZE`` m. Then
    adds one ``<touch>`` sensor per toe site, ``touch_front_left`` etc., and a ``home``
    keyframe: the state reached after settling for ``_DMC_SETTLE_TIME`` s from the default
    pose (torso 0.57 m up, joints at 0) with every actuator at 0, its neutral posture. The
    model keeps its own options (timestep 0.005 s, Euler integrator).

    Raises:
        ModelError: dm-control is missing, or its quadruped lacks an element edited here.
    """
    path = dmc_suite_dir() / "quadruped.xml" if path is None else Path(path)
    if not path.is_file():
        raise ModelError(f"dm-control's quadruped model {path} does not exist")
    spec = mujoco.MjSpec.from_file(str(path))
    try:
        for name in ("wall_px", "wall_py", "wall_nx", "wall_ny", "terrain"):
            spec.delete(_find(spec.geom, name, "geom", path))
        spec.delete(_find(spec.body, "ball", "body", path))
        spec.delete(_find(spec.site, "target", "site", path))
        spec.delete(_find(spec.hfield, "terrain", "hfield", path))
        for sensor in list(spec.sensors):
            if sensor.type == mujoco.mjtSensor.mjSENS_RANGEFINDER:
                spec.delete(sensor)
        _find(spec.geom, "floor", "geom", path).size = [_DMC_FLOOR_SIZE, _DMC_FLOOR_SIZE, 0.5]
        for leg in _DMC_LEGS:
            _find(spec.site, f"toe_{leg}", "site", path)
            spec.add_sensor(
                name=f"touch_{leg}",
                type=mujoco.mjtSensor.mjSENS_TOUCH,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=f"toe_{leg}",
            )
        model = spec.compile()
    except ValueError as e:
        if isinstance(e, ModelError):
            raise
        text = "; ".join(line.strip() for line in str(e).splitlines() if line.strip())
        raise ModelError(f"{path} does not compile: {text}") from e
    data = mujoco.MjData(model)
    for _ in range(int(round(_DMC_SETTLE_TIME / model.opt.timestep))):
        mujoco.mj_step(model, data)
    spec.add_key(
        name="home",
        qpos=data.qpos.tolist(),
        act=data.act.tolist(),
        ctrl=[0.0] * model.nu,
    )
    return spec


def _find(getter, name: str, kind: str, path: Path):
    element = getter(name)
    if element is None:
        raise ModelError(f"{path} has no {kind} {name!r}")
    return element


DMC_QUADRUPED = RobotSpec(
    name="dmc-quadruped",
    hip_actuators=tuple(f"yaw_{leg}" for leg in _DMC_LEGS),
    knee_actuators=tuple(f"lift_{leg}" for leg in _DMC_LEGS),
    hip_joints=tuple(f"yaw_{leg}" for leg in _DMC_LEGS),
    # lift = (pitch - ankle) / 2: the pitch joint moves most when the lift changes.
    knee_joints=tuple(f"pitch_{leg}" for leg in _DMC_LEGS),
    # The legs point diagonally out; +yaw turns a leg counter-clockwise seen from above,
    # which moves a right foot forward and a left foot backward.
    hip_sign=(-1.0, 1.0, -1.0, 1.0),
    # A larger lift-tendon length extends the leg (raises the torso).
    knee_sign=(-1.0, -1.0, -1.0, -1.0),
    hip_neutral=(0.0, 0.0, 0.0, 0.0),
    knee_neutral=(0.0, 0.0, 0.0, 0.0),
    other_neutral=tuple((f"extend_{leg}", 0.0) for leg in _DMC_LEGS),
    torso_body="torso",
    foot_sensors=tuple(f"touch_{leg}" for leg in _DMC_LEGS),
    standing_height=0.454,
    hip_height=0.454,
    home_key="home",
    camera="y",
    builder=dmc_quadruped_spec,
    # A 107 kg robot with long legs: the 0.25 rad / 0.4 rad of ours leaves its feet loaded
    # and it shuffles in place (0.0 +- 0.03 m/s in every mode, hip phase errors up to 0.25
    # cycles). A 0.5 rad swing and a 1.0 rad lift make walk reach +0.32 m/s and trot +0.23;
    # 0.7 rad, 1.2 rad and a 0.6 duty factor move 7 of 8 modes forward (assets/robots/dmc-quadruped.toml,
    # experiments/tune_mapping.py).
    mapping=LegMapping(hip_amplitude=0.7, knee_lift=1.2, duty_factor=0.6),
)
"""dm_control's suite quadruped (about 107 kg), loaded from the installed package."""


ROBOTS: dict[str, RobotSpec] = {r.name: r for r in (QUADRUPED, DMC_QUADRUPED)}
"""Registered robots by name."""


def get_robot(name) -> RobotSpec:
    """A robot from a registry name, a description file's path, or a :class:`RobotSpec`.

    Registry names (:data:`cpg_mj.robots.describe.REGISTRY`) are description files in
    ``assets/robots/``; a robot loaded from any description in this process is also
    found by its ``name``. See :func:`cpg_mj.robots.describe.load_description`.

    Raises:
        ModelError: unknown name; the message lists the valid names.
    """
    from cpg_mj.robots import describe

    if isinstance(name, RobotSpec):
        return name
    if isinstance(name, Path) or (isinstance(name, str) and name.endswith(".toml")):
        return describe.load_description(name)
    if isinstance(name, str):
        spec = describe.loaded(name)
        if spec is not None:
            return spec
        if name in describe.REGISTRY:
            return describe.load_description(describe.ROBOT_FILES / describe.REGISTRY[name])
    valid = ", ".join(describe.REGISTRY)
    raise ModelError(f"unknown robot {name!r}: use one of {valid}, or a description file (.toml)")
