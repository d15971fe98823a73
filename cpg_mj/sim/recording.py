"""One recording of one simulation: what the physics produced, read by everything after it.

:func:`cpg_mj.sim.simulation.simulate` returns :class:`Recording` objects; metrics
(:mod:`cpg_mj.metrics.measures`), plots, rendering and the report read them; ``cpg-mj simulate``
and ``evaluate`` save them as ``.npz`` files (:meth:`Recording.save`) that
:meth:`Recording.load` reads back. A recording is also a read-only mapping
(``rec["torso_up"]``, ``dict(rec)``, ``np.savez(f, **rec)``) over the fields it holds.

Fields (T samples at the control rate; sample k is the state after k + 1 control steps;
legs in the paper's order LF, RF, LH, RH):

==================  ==========  ======================================================
``t``               (T,)        time, s, strictly increasing
``torso_pos``       (T, 3)      torso position, world frame, m
``torso_quat``      (T, 4)      torso orientation, world frame, (w, x, y, z)
``torso_up``        (T,)        torso z-axis . world z (1 upright, -1 upside down)
``hip_angle``       (T, 4)      hip angle from neutral, rad, + = foot forward
``foot_contact``    (T, 4)      foot touching the ground (bool)
``power``           (T,)        sum over actuators of abs(force x velocity), W, mean
                                over the physics substeps of the control step
``mass``            scalar      total robot mass, kg
``knee_angle``      (T, 4)      knee joint angle, rad (optional)
``foot_force``      (T, 4)      foot touch-sensor reading, N (optional)
``cpg_x``           (T, 4)      CPG outputs x_i driving the step (optional)
``ctrl``            (T, nu)     actuator targets sent (optional)
``mode_index``      (T,)        index of the schedule entry in force (optional)
``qpos``            (T, nq)     MuJoCo generalized positions (optional; for rendering)
``actuator_power``  (T, nu)     signed force x velocity of each actuator, W, mean over
                                the physics substeps (optional; positive work)
``actuator_force_sq`` (T, nu)   force^2 of each actuator, mean over the substeps
                                (optional; the motor model's Joule heating)
``push_time_s``     (P,)        times of velocity kicks, s (optional; push scenario)
``push_dv_mps``     (P, 3)      each kick's change of torso linear velocity, world, m/s
``failure``         str         '' or why the simulation stopped (diverged, warning)
``failure_time``    scalar      when it did, s (NaN if it did not)
``seed``            int         the run's seed (-1 if unknown)
``schedule``        str         the mode schedule, as ``cpg-mj`` writes it
``robot``           str         the robot's name
``frequency_hz``    scalar      gait frequency, Hz
``standing_height`` scalar      torso height standing, m (the fall rule's reference)
``hip_height``      scalar      hip height standing, m (the Froude number's length)
``control_dt``      scalar      control period, s
==================  ==========  ======================================================

The formulas that turn MuJoCo state into ``torso_up`` and ``hip_angle`` live in one
place, :mod:`cpg_mj.robots.spec` (:func:`~cpg_mj.robots.spec.torso_up_from_quat`,
:meth:`~cpg_mj.robots.spec.RobotSpec.hip_angles_from_qpos`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cpg_mj.util import io
from cpg_mj.util.errors import ParameterError
from cpg_mj.util.validation import excerpt

LEGS = ("LF", "RF", "LH", "RH")

PER_SAMPLE_FIELDS = ("torso_pos", "torso_quat", "torso_up", "hip_angle", "foot_contact", "power")
"""Required per-sample fields, in the order their non-finite check runs."""

OPTIONAL_ARRAYS = ("knee_angle", "foot_force", "cpg_x", "ctrl", "mode_index", "qpos", "actuator_power",
                   "actuator_force_sq")
"""Per-sample fields a recording may leave out (a hand-made one for the metrics)."""

SCALARS = ("mass", "failure", "failure_time", "seed", "schedule", "robot", "frequency_hz",
           "standing_height", "hip_height", "control_dt")

_WIDTHS = {"torso_pos": 3, "torso_quat": 4, "hip_angle": 4, "foot_contact": 4,
           "knee_angle": 4, "foot_force": 4, "cpg_x": 4}
_STRINGS = ("failure", "schedule", "robot")
_NAN = math.nan


@dataclasses.dataclass(frozen=True, eq=False)
class Recording(Mapping):
    """A recorded run (fields and units in the module docstring)."""

    t: np.ndarray
    torso_pos: np.ndarray
    torso_quat: np.ndarray
    torso_up: np.ndarray
    hip_angle: np.ndarray
    foot_contact: np.ndarray
    power: np.ndarray
    mass: float
    knee_angle: np.ndarray | None = None
    foot_force: np.ndarray | None = None
    cpg_x: np.ndarray | None = None
    ctrl: np.ndarray | None = None
    mode_index: np.ndarray | None = None
    qpos: np.ndarray | None = None
    actuator_power: np.ndarray | None = None
    actuator_force_sq: np.ndarray | None = None
    push_time_s: np.ndarray | None = None
    push_dv_mps: np.ndarray | None = None
    failure: str = ""
    failure_time: float = _NAN
    seed: int = -1
    schedule: str = ""
    robot: str = ""
    frequency_hz: float = _NAN
    standing_height: float = _NAN
    hip_height: float = _NAN
    control_dt: float = _NAN

    # ------------------------------------------------------------------ mapping view
    def _present(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None]

    def __getitem__(self, key: str) -> Any:
        if key not in _FIELD_NAMES or getattr(self, key) is None:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._present())

    def __len__(self) -> int:
        return len(self._present())

    __eq__ = object.__eq__
    __hash__ = object.__hash__

    # ------------------------------------------------------------------ derived
    @property
    def dt(self) -> float:
        """Sample spacing, s (median of the time steps)."""
        return float(np.median(np.diff(self.t)))

    @property
    def fell(self) -> bool:
        """The simulation recorded a failure (diverged, warning); see also the metrics' fall rule."""
        return bool(self.failure)

    def replace(self, **changes) -> "Recording":
        """A copy with some fields changed (validated again)."""
        return Recording.from_mapping({**dict(self), **changes})

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> Path:
        """Write the recording as an ``.npz`` file, atomically (the ``cpg-mj simulate`` format)."""
        return io.save_recording(path, self)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Recording":
        """Read a recording written by :meth:`save` (or any npz with the required fields).

        Raises:
            ParameterError: unreadable file, or a field missing or of the wrong shape.
        """
        try:
            with np.load(path, allow_pickle=False) as npz:
                data = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError) as exc:
            raise ParameterError(f"cannot read recording {os.fspath(path)!r}: {exc}") from None
        return cls.from_mapping(data)

    @classmethod
    def from_mapping(cls, rec: Mapping) -> "Recording":
        """Validate a mapping of fields into a Recording.

        Raises:
            ParameterError: a required field is missing or has the wrong shape, ``t`` is
                not finite and strictly increasing, or ``mass`` is not a finite positive
                number; the message names the field.
        """
        if isinstance(rec, Recording):
            return rec
        if not isinstance(rec, Mapping):
            raise ParameterError(f"recording must be a mapping or an .npz path, got {type(rec).__name__}")
        for key in ("t", *PER_SAMPLE_FIELDS, "mass"):
            if key not in rec:
                raise ParameterError(f"recording is missing field {key!r}")
        t = np.asarray(rec["t"], dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError(f"recording field 't' must have shape (T,) with T >= 2, got {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("recording field 't' must be finite and strictly increasing")
        T = t.size
        kw: dict[str, Any] = {"t": t}
        for key in (*PER_SAMPLE_FIELDS, *OPTIONAL_ARRAYS):
            if key not in rec or rec[key] is None:
                continue
            raw = np.asarray(rec[key])
            if raw.dtype.kind not in "biuf":
                raise ParameterError(f"recording field {key!r} must be numeric")
            a = raw if key in ("foot_contact", "mode_index") else raw.astype(float, copy=False)
            want_w = _WIDTHS.get(key)
            ok = a.ndim >= 1 and a.shape[0] == T
            if key in _WIDTHS:
                ok = ok and a.shape == (T, want_w)
            elif key in ("torso_up", "power", "mode_index"):
                ok = ok and a.ndim == 1
            else:  # ctrl, qpos: (T, any)
                ok = ok and a.ndim == 2
            if not ok:
                shape = f"(T, {want_w})" if want_w else "(T,)" if key in ("torso_up", "power", "mode_index") else "(T, n)"
                raise ParameterError(f"recording field {key!r} must have shape {shape} with T = {T}, got {a.shape}")
            kw[key] = a
        if rec.get("push_time_s") is not None or rec.get("push_dv_mps") is not None:
            pt = np.asarray(rec.get("push_time_s", np.empty(0)), dtype=float).reshape(-1)
            pv = np.asarray(rec.get("push_dv_mps", np.empty((0, 3))), dtype=float)
            if pv.ndim != 2 or pv.shape != (pt.size, 3):
                raise ParameterError(
                    f"recording field 'push_dv_mps' must have shape (P, 3) with P = {pt.size} push times, got {pv.shape}")
            kw["push_time_s"], kw["push_dv_mps"] = pt, pv
        for key in SCALARS:
            if key not in rec:
                continue
            v = _scalar(rec[key], key)
            if key in _STRINGS:
                v = v.decode(errors="replace") if isinstance(v, bytes) else ("" if v is None else str(v))
            elif key == "seed":
                v = -1 if v is None else int(v)
            else:
                try:
                    v = _NAN if v is None else float(v)
                except (TypeError, ValueError):
                    raise ParameterError(f"recording field {key!r} must be a number, got {excerpt(v)}") from None
            kw[key] = v
        mass = kw["mass"]
        if not (math.isfinite(mass) and mass > 0):
            raise ParameterError(f"recording field 'mass' must be a finite mass > 0 kg, got {mass}")
        return cls(**kw)


_FIELD_NAMES = frozenset(f.name for f in dataclasses.fields(Recording))


def _scalar(value: Any, field: str) -> Any:
    a = np.asarray(value)
    if a.size != 1:
        raise ParameterError(f"recording field {field!r} must be a scalar, got shape {a.shape}")
    return a.reshape(()).item()


def as_recording(rec: "Recording | Mapping | str | os.PathLike") -> Recording:
    """A :class:`Recording` from a Recording, a mapping of its fields or an ``.npz`` path."""
    if isinstance(rec, Recording):
        return rec
    if isinstance(rec, (str, os.PathLike)):
        return Recording.load(rec)
    return Recording.from_mapping(rec)
