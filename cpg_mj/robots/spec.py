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

The registered robots are description files (:mod:`cpg_mj.robots.registry`).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
import math
import pickle
from pathlib import Path
from typing import Callable, Sequence

import mujoco
import numpy as np

from cpg_mj.robots.legs import LegMapping
from cpg_mj.robots.mjcf import (
    actuator_kind,
    attribute_location,
    element_location,
    one_line,
    range_location,
    xml_problem,
)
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
        provenance: file hashes and derived values (:func:`cpg_mj.robots.registry.robot_provenance`).
        motor: the actuators' motor model for the electrical energy estimate
            (:class:`cpg_mj.robots.motor.MotorModel`), or ``None`` for
            :data:`cpg_mj.robots.motor.DEFAULT_MOTOR`.
        mjcf: ``(xml, model_dir)``: the edited MJCF behind ``compiled`` (servos, sensors,
            keyframe) as text, and the folder its mesh and texture files are relative to;
            :meth:`model_spec` rebuilds an editable MjSpec from it in any process (the
            rough-ground scenario adds its terrain there). ``None`` for a spec not derived
            from a description.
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
    mjcf: tuple[str, str] | None = dataclasses.field(default=None, repr=False, compare=False)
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
            text = one_line(str(e))
            if self.builder is None:
                # MuJoCo's message names neither an included file that fails to parse nor
                # the file of the element it complains about: find them ourselves.
                problem = xml_problem(Path(self.xml_path))
                if problem:
                    raise ModelError(f"robot {self.name!r}: {problem} (loading {self.source})") from e
                text += element_location(Path(self.xml_path), text)
            raise ModelError(f"robot {self.name!r}: {self.source} does not compile: {text}") from e
        layout = self.bind(model)
        if self._layout is None:
            object.__setattr__(self, "_layout", layout)
        return model

    def model_spec(self) -> mujoco.MjSpec:
        """A new, editable :class:`mujoco.MjSpec` of this robot's model, for models built
        on it (the rough-ground scenario).

        A described robot's spec is rebuilt from :attr:`mjcf` (carried by the spec, so a
        process that received it by pickle needs neither the description file nor a
        cache); its values are then copied from ``compiled``, since the MJCF text holds
        numbers to fewer digits than the compiled model. (``MjSpec.copy_back`` takes
        only a model compiled from that spec: a pickled model has lost its signature,
        so the compiled values go through a fresh compilation first.)
        """
        if self.mjcf is not None and self.compiled is not None:
            xml, model_dir = self.mjcf
            spec = mujoco.MjSpec.from_string(xml)
            spec.modelfiledir = model_dir
            fresh = spec.compile()
            for name in dir(fresh):
                if name.startswith("_"):
                    continue
                dst = getattr(fresh, name)
                if isinstance(dst, np.ndarray) and dst.size:
                    src = getattr(self.compiled, name)
                    if src.shape != dst.shape:
                        raise ModelError(f"robot {self.name!r}: its MJCF does not match its compiled model ({name})")
                    dst[...] = src
            spec.copy_back(fresh)
            return spec
        if self.builder is not None:
            return self.builder()
        if self.xml_path is None:
            raise ModelError(f"robot {self.name!r}: neither xml_path nor builder is set")
        return mujoco.MjSpec.from_file(str(self.xml_path))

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
                kind = actuator_kind(model, int(a))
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
            at = attribute_location(xml, "option", "timestep") if xml else ""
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
                at = range_location(xml, kind, attr) if xml else ""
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
