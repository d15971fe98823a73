"""The van der Pol CPG network of Tokiwa & Yamakawa, integrated with fixed-step RK4.

Equations (paper, section 2):

- CPG_i (eq. 1-3): ``x_i'' - 2 eps (A^2 - x_i^2) x_i' + B_i^2 x_i = 0`` with
  ``B_i = B + b_i`` and ``b_i = k (x_i - X_i)``, passed through the dead zone chosen by
  :attr:`CPGParams.dead_zone`.
- Rhythm generator (eq. 4): ``x_R'' - 2 eps (A^2 - x_R^2) x_R' + B^2 x_R = 0``.
- Target selector (eq. 5): ``X_i = c_i1 x_R + c_i2 tau x_R'``.
- ``tau = 2A / max(x_R')`` (eq. 6), measured on the rhythm generator's own limit cycle
  by :func:`measure_tau`.

State layout: ``x`` and ``v`` (= dx/dt) of shape ``(batch, n + 1)``; column 0 is the
rhythm generator, columns 1..n are CPG_1..CPG_n. Every network of a batch advances in
one numpy call; each may have its own parameters, step and transition matrix, but all
share one dead-zone reading.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Iterable, Sequence, Union

import numpy as np

from cpg_mj.network import jit
from cpg_mj.network.modes import TransitionMatrix
from cpg_mj.network.params import CPGParams
from cpg_mj.util.errors import ModeError, ParameterError, SimulationFailure

ModesLike = Union[TransitionMatrix, Sequence[TransitionMatrix], np.ndarray]


@functools.lru_cache(maxsize=256)
def measure_tau(A: float, B: float, eps: float) -> float:
    """``tau = 2A / max(dx_R/dt)`` on the rhythm generator's limit cycle (eq. 6).

    The rhythm generator is integrated alone with RK4 (2000 steps per nominal period)
    from ``(2A, 0)`` for 60 periods; ``max dx_R/dt`` is taken over the last 5, refined
    by a parabola through the largest sample and its neighbours.
    """
    period = 2 * math.pi / B
    per = 2000
    h = period / per
    x, v = 2 * A, 0.0

    def f(x, v):
        return v, 2 * eps * (A * A - x * x) * v - B * B * x

    xs = np.empty(5 * per)
    vs = np.empty(5 * per)
    total = 60 * per
    for i in range(total):
        k1x, k1v = f(x, v)
        k2x, k2v = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = f(x + h * k3x, v + h * k3v)
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        j = i - (total - 5 * per)
        if j >= 0:
            xs[j], vs[j] = x, v
    j = int(np.argmax(vs))
    j = min(max(j, 1), vs.size - 2)
    y0, y1, y2 = vs[j - 1], vs[j], vs[j + 1]
    den = y0 - 2 * y1 + y2
    vmax = y1 - 0.125 * (y2 - y0) ** 2 / den if den != 0 else y1
    return float(2 * A / vmax)


def dead_zone(b: np.ndarray, reading: str, width) -> np.ndarray:
    """Apply a dead-zone reading (see :data:`cpg_mj.network.params.DEAD_ZONES`) to ``b``."""
    if reading == "none":
        return b
    if reading == "symmetric":
        return np.where(np.abs(b) > width, b, 0.0)
    if reading == "upper":
        return np.where(b > width, b, 0.0)
    if reading == "soft":
        return np.sign(b) * np.maximum(np.abs(b) - width, 0.0)
    raise ParameterError(f"unknown dead_zone reading {reading!r}")


def _as_coeffs(modes: ModesLike, batch: int | None, fractional: bool = False) -> np.ndarray:
    if isinstance(modes, TransitionMatrix):
        arr = modes.array[None]
    elif isinstance(modes, np.ndarray) and modes.dtype != object:
        arr = np.asarray(modes, dtype=float)
        if arr.ndim == 2:
            arr = arr[None]
    else:
        mats = list(modes)
        if not all(isinstance(m, TransitionMatrix) for m in mats):
            raise ModeError("modes must be TransitionMatrix objects or an array (batch, n, 2)")
        if len({m.n for m in mats}) > 1:
            raise ModeError("all modes of a batch must have the same number of CPGs")
        arr = np.stack([m.array for m in mats]) if mats else np.zeros((0, 1, 2))
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise ModeError(f"transition matrices must have shape (batch, n, 2), got {arr.shape}")
    if fractional:
        if not (np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= 1.0)):
            raise ModeError("blended coefficients must be finite numbers in [-1, 1]")
    elif not np.all(np.isin(arr, (-1.0, 0.0, 1.0))):
        raise ModeError("transition matrix coefficients must be -1, 0 or 1")
    if batch is not None and arr.shape[0] not in (1, batch):
        raise ModeError(f"got {arr.shape[0]} transition matrices for a batch of {batch}")
    if batch is not None and arr.shape[0] == 1:
        arr = np.repeat(arr, batch, axis=0)
    return arr


@dataclasses.dataclass
class NetworkState:
    """A copy of a network's state: enough to resume it bit for bit."""

    x: np.ndarray
    v: np.ndarray
    coeffs: np.ndarray
    steps: np.ndarray


class CPGNetwork:
    """A batch of CPG networks (one rhythm generator and n CPGs each).

    Args:
        params: one :class:`CPGParams` for every network, or one per network.
        modes: a :class:`TransitionMatrix`, a sequence of them (one per network), or an
            array ``(batch, n, 2)``.
        batch: number of networks; defaults to the number of params or modes given.
        x0, v0: optional initial state ``(batch, n + 1)``; default: each params'
            ``rg_init`` and ``cpg_init``.

    Raises:
        ParameterError: mismatched params, modes or state; a non-finite initial state;
            an oscillator starting at rest, ``(x, dx/dt) = (0, 0)``: an equilibrium of
            eq. (1)-(4) that never oscillates.

    The network time step of each network is its ``params.dt``; :meth:`step` advances
    every network by one RK4 step.
    """

    def __init__(
        self,
        params: Union[CPGParams, Sequence[CPGParams]],
        modes: ModesLike,
        batch: int | None = None,
        x0: np.ndarray | None = None,
        v0: np.ndarray | None = None,
    ):
        plist = [params] if isinstance(params, CPGParams) else list(params)
        if not plist or not all(isinstance(p, CPGParams) for p in plist):
            raise ParameterError("params must be a CPGParams or a non-empty sequence of them")
        if len({p.dead_zone for p in plist}) > 1:
            raise ParameterError("all networks of a batch must share one dead_zone reading")
        coeffs = _as_coeffs(modes, None)
        if batch is None:
            batch = max(len(plist), coeffs.shape[0])
        if len(plist) not in (1, batch):
            raise ParameterError(f"got {len(plist)} params for a batch of {batch}")
        if len(plist) == 1:
            plist = plist * batch
        self.params = tuple(plist)
        self.batch = batch
        self.coeffs = _as_coeffs(coeffs, batch).copy()
        self.n = self.coeffs.shape[1]
        self.dead_zone = plist[0].dead_zone

        def col(name):
            return np.array([float(getattr(p, name)) for p in plist])[:, None]

        self.A, self.B, self.eps, self.k, self.dt = (col(f) for f in ("A", "B", "eps", "k", "dt"))
        self.width = col("dead_zone_width")
        self.tau = np.array(
            [p.tau if p.tau is not None else measure_tau(p.A, p.B, p.eps) for p in plist]
        )[:, None]
        with np.errstate(over="ignore"):  # a huge A or B overflows; run_network reports it
            self._A2 = self.A**2
            self._B2 = self.B**2
            self._2eps = 2 * self.eps
        # the per-network columns the compiled loop reads (jit.kernel), contiguous
        self._columns = tuple(np.ascontiguousarray(c, dtype=float) for c in
                              (self.k, self.width, self._A2, self._2eps, self._B2, self.B))
        self._sync_coeffs()
        self._kernel = jit.kernel(self.dead_zone)
        self._no_samples = (np.empty((0, batch, self.n)), np.empty((0, batch, self.n)), np.empty((batch, 0), dtype=bool))
        if x0 is None or v0 is None:
            for p in plist:
                if p.n != self.n:
                    raise ParameterError(
                        f"cpg_init holds {p.n} CPGs but the transition matrix has {self.n}"
                    )
            init = np.array([[p.rg_init, *p.cpg_init] for p in plist])  # (batch, n+1, 2)
            x0 = init[..., 0] if x0 is None else x0
            v0 = init[..., 1] if v0 is None else v0
        self.x = np.array(np.broadcast_to(np.asarray(x0, float), (batch, self.n + 1)))
        self.v = np.array(np.broadcast_to(np.asarray(v0, float), (batch, self.n + 1)))
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.v))):
            raise ParameterError("initial state must be finite")
        # (x, dx/dt) = (0, 0) is an equilibrium of every oscillator of eq. (1)-(4): the
        # acceleration there is 0 whatever b_i is, so it would never oscillate.
        rest = (self.x == 0) & (self.v == 0)
        if rest.any():
            j, c = (int(a[0]) for a in np.nonzero(rest))
            who = "the rhythm generator (x_R, dx_R)" if c == 0 else f"CPG{c} (x_{c}, dx_{c})"
            where = f" of network {j}" if batch > 1 else ""
            raise ParameterError(
                f"initial state{where}: {who} = (0, 0) is an equilibrium that never "
                "oscillates; start it anywhere else"
            )
        self.steps = np.zeros(batch, dtype=np.int64)

    # ----------------------------------------------------------------- dynamics
    def targets(self, x: np.ndarray | None = None, v: np.ndarray | None = None) -> np.ndarray:
        """Target signals ``X_i`` (eq. 5), shape ``(batch, n)``."""
        x = self.x if x is None else x
        v = self.v if v is None else v
        return self.coeffs[..., 0] * x[:, :1] + self.coeffs[..., 1] * (self.tau * v[:, :1])

    def phase_control(self, x: np.ndarray | None = None, v: np.ndarray | None = None) -> np.ndarray:
        """``b_i = k (x_i - X_i)`` after the dead zone (eq. 3), shape ``(batch, n)``."""
        x = self.x if x is None else x
        b = self.k * (x[:, 1:] - self.targets(x, v))
        return dead_zone(b, self.dead_zone, self.width)

    def _accel(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        # The hot path of every step: the same algebra as targets() and phase_control(),
        # with tau folded into the coefficients (kept in sync by set_modes).
        xr = x[:, :1]
        xc = x[:, 1:]
        b = self.k * (xc - (self._c1 * xr + self._c2tau * v[:, :1]))
        if self.dead_zone == "upper":
            b *= b > self.width
        elif self.dead_zone != "none":
            b = dead_zone(b, self.dead_zone, self.width)
        a = self._2eps * (self._A2 - x * x) * v
        a[:, :1] -= self._B2 * xr
        f = self.B + b
        a[:, 1:] -= f * f * xc
        return a

    def _sync_coeffs(self) -> None:
        self._c1 = np.ascontiguousarray(self.coeffs[..., 0])
        self._c2tau = np.ascontiguousarray(self.coeffs[..., 1] * self.tau)

    def step(self, nsteps: int = 1) -> None:
        """Advance every network by ``nsteps`` RK4 steps of its own ``dt``."""
        if self._kernel is not None:
            self._compiled(nsteps, *self._no_samples)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                self.x, self.v = self._rk4(self.x, self.v, self.dt, nsteps)
        self.steps += nsteps

    def _compiled(self, nsteps: int, xs: np.ndarray, vs: np.ndarray, finite: np.ndarray) -> None:
        """The compiled loop (:func:`cpg_mj.network.jit.kernel`) on copies of the state,
        which then become the state; ``finite.shape[1]`` samples of ``nsteps`` steps each
        (none: ``nsteps`` steps once)."""
        x, v = np.array(self.x, dtype=float), np.array(self.v, dtype=float)
        self._kernel(x, v, np.ascontiguousarray(self.dt, dtype=float), int(nsteps), self._c1, self._c2tau,
                     *self._columns, jit.ZONES[self.dead_zone], xs, vs, finite)
        self.x, self.v = x, v

    def sample(self, samples: int, nsteps: int, xs: np.ndarray, vs: np.ndarray, finite: np.ndarray) -> None:
        """``samples`` times: the outputs and their derivatives into ``xs[t]``, ``vs[t]``
        (samples, batch, n), then :meth:`step` ``(nsteps)``, then :meth:`check_finite` into
        ``finite[:, t]`` (batch, samples). The same numbers as those calls in turn; with the
        compiled loop, one call."""
        if self._kernel is None:
            for t in range(samples):
                xs[t] = self.outputs
                vs[t] = self.velocities
                self.step(nsteps)
                finite[:, t] = self.check_finite()
            return
        self._compiled(nsteps, xs, vs, finite)
        self.steps += samples * nsteps

    def _rk4(self, x, v, h, nsteps):
        for _ in range(nsteps):
            a1 = self._accel(x, v)
            x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
            a2 = self._accel(x2, v2)
            x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = self._accel(x3, v3)
            x4, v4 = x + h * v3, v + h * a3
            a4 = self._accel(x4, v4)
            x = x + (h / 6) * (v + 2 * v2 + 2 * v3 + v4)
            v = v + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
        return x, v

    def set_modes(self, modes: ModesLike, ids: Iterable[int] | None = None) -> None:
        """Switch the transition matrix of all networks, or of those in ``ids``, live."""
        if ids is None:
            new = _as_coeffs(modes, self.batch)
            if new.shape[1] != self.n:
                raise ModeError(f"mode has {new.shape[1]} CPGs, the network has {self.n}")
            self.coeffs[:] = new
            self._sync_coeffs()
        else:
            ids = np.asarray(list(ids), dtype=int)
            new = _as_coeffs(modes, len(ids))
            if new.shape[1] != self.n:
                raise ModeError(f"mode has {new.shape[1]} CPGs, the network has {self.n}")
            self.coeffs[ids] = new
            self._sync_coeffs()

    def set_coeffs(self, coeffs: np.ndarray, ids: Iterable[int]) -> None:
        """Set fractional coefficients ``c`` (each in [-1, 1]) of networks ``ids``, live.

        Used to blend one transition matrix into another over part of a cycle (a smoothed
        mode switch, :attr:`cpg_mj.sim.config.SimConfig.switch_blend_cycles`): eq. (5) is linear in
        ``c``, so ``X_i = c_i1 x_R + c_i2 tau x_R'`` stays defined for any real ``c``. Integer
        modes go through :meth:`set_modes`, whose results this method does not change.

        Args:
            coeffs: array ``(len(ids), n, 2)`` (or ``(n, 2)`` for every id).
            ids: the networks to change.

        Raises:
            ModeError: a wrong shape, or a coefficient that is not finite or outside [-1, 1].
        """
        ids = np.asarray(list(ids), dtype=int)
        new = _as_coeffs(np.asarray(coeffs, dtype=float), len(ids), fractional=True)
        if new.shape[1] != self.n:
            raise ModeError(f"coefficients have {new.shape[1]} CPGs, the network has {self.n}")
        self.coeffs[ids] = new
        self._sync_coeffs()

    # -------------------------------------------------------------------- views
    @property
    def outputs(self) -> np.ndarray:
        """CPG outputs ``x_1..x_n``, shape ``(batch, n)``."""
        return self.x[:, 1:]

    @property
    def velocities(self) -> np.ndarray:
        """CPG output derivatives ``dx_i/dt``, shape ``(batch, n)``."""
        return self.v[:, 1:]

    def check_finite(self) -> np.ndarray:
        """Boolean ``(batch,)``: which networks still have a finite state."""
        return np.isfinite(self.x).all(axis=1) & np.isfinite(self.v).all(axis=1)

    def get_state(self) -> NetworkState:
        """A copy of the full state, for checkpoints."""
        return NetworkState(self.x.copy(), self.v.copy(), self.coeffs.copy(), self.steps.copy())

    def set_state(self, state: NetworkState) -> None:
        """Restore a state taken with :meth:`get_state`."""
        self.x, self.v = state.x.copy(), state.v.copy()
        self.coeffs[:] = state.coeffs
        self._sync_coeffs()
        self.steps = state.steps.copy()


def ideal_state(params: CPGParams, mode: TransitionMatrix, theta: float = 0.0) -> tuple:
    """A state on the nominal limit cycle, each CPG at its mode's intended lag.

    ``x = 2A cos(phi)``, ``dx/dt = -2A B sin(phi)`` with ``phi = theta`` for the rhythm
    generator and ``phi = theta - 2 pi lag_i`` for CPG_i (NaN lags start at ``theta``).
    Returns ``(x0, v0)``, each of shape ``(n + 1,)``.
    """
    lags = np.nan_to_num(mode.intended_lags, nan=0.0)
    phi = np.concatenate([[theta], theta - 2 * np.pi * lags])
    amp = 2 * params.A
    return amp * np.cos(phi), -amp * params.B * np.sin(phi)


def limit_cycle_state(params: CPGParams, mode: TransitionMatrix, theta: float = 0.0, cycles: float = 10.0):
    """A state that has settled on the locked limit cycle of ``mode``.

    Starts from :func:`ideal_state` and integrates ``cycles`` nominal periods so that the
    waveform and the small residual phase offsets are those of the real network.
    Returns ``(x0, v0)`` of shape ``(n + 1,)``.
    """
    x, v = limit_cycle_states(params, [mode], theta, cycles)
    return x[0], v[0]


def limit_cycle_states(params: CPGParams, modes: Sequence[TransitionMatrix], theta: float = 0.0,
                       cycles: float = 10.0):
    """:func:`limit_cycle_state` for several modes at once, in one batched network.

    Returns ``(x0, v0)`` of shape ``(len(modes), n + 1)``.
    """
    starts = [ideal_state(params, m, theta) for m in modes]
    x0 = np.array([a for a, _ in starts])
    v0 = np.array([b for _, b in starts])
    net = CPGNetwork(params, list(modes), x0=x0, v0=v0)
    net.step(int(round(cycles * params.period / params.dt)))
    if not net.check_finite().all():
        raise SimulationFailure("CPG network diverged while settling onto its limit cycle")
    return net.x.copy(), net.v.copy()


def dead_band_cycles(params: CPGParams) -> float:
    """Largest phase error (cycles) the dead zone leaves uncorrected on the limit cycle.

    Two sinusoids of amplitude 2A a lag ``d`` apart differ by at most
    ``4A sin(pi d)``; ``b_i`` stays inside a dead zone of width w while
    ``k 4A sin(pi d) <= w``, so errors below ``asin(w / (4 k A)) / pi`` are not
    corrected (0.048 cycles with the paper's values). 0 for the ``none`` reading.
    """
    if params.dead_zone == "none" or params.k == 0:
        return 0.0 if params.dead_zone == "none" else 0.5
    r = params.dead_zone_width / (4 * params.k * params.A)
    return 0.5 if r >= 1 else math.asin(r) / math.pi


MAX_STEPS = 10**7
"""Most steps :func:`run_network` records (about 2 GB of arrays for four CPGs)."""


def run_network(params: CPGParams, schedule, steps: int, x0=None, v0=None) -> dict:
    """Integrate one network through a mode-switch schedule, recording every step.

    Args:
        params: network parameters.
        schedule: a :class:`cpg_mj.network.schedule.Schedule` (steps in RK4 steps).
        steps: number of recorded samples; sample s is the state after s steps.
        x0, v0: optional initial state ``(n + 1,)``; default from ``params``.

    Returns:
        dict of arrays: ``t`` (steps,) step index, ``time`` (steps,) network time,
        ``x`` (steps, n), ``v`` (steps, n), ``b`` (steps, n) the phase control acting
        at each sample, ``X`` (steps, n) the targets, ``x_r`` and ``dx_r`` (steps,),
        ``tau`` the measured tau, and ``mode_index`` (steps,) the schedule entry active.

    Raises:
        SimulationFailure: the state became non-finite (the message gives the step).
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 1 <= steps <= MAX_STEPS:
        raise ParameterError(f"steps must be an integer in [1, {MAX_STEPS}], got {steps!r:.40}")
    if not isinstance(params, CPGParams):
        raise ParameterError(f"params must be a CPGParams, got {type(params).__name__}")
    if not hasattr(schedule, "entries"):
        raise ParameterError(f"schedule must be a Schedule (cpg_mj.parse_schedule), got {type(schedule).__name__}")
    entries = schedule.entries
    net = CPGNetwork(
        params,
        entries[0][1],
        x0=None if x0 is None else np.asarray(x0)[None],
        v0=None if v0 is None else np.asarray(v0)[None],
    )
    n = net.n
    out = {
        "x": np.empty((steps, n)),
        "v": np.empty((steps, n)),
        "b": np.empty((steps, n)),
        "X": np.empty((steps, n)),
        "x_r": np.empty(steps),
        "dx_r": np.empty(steps),
        "mode_index": np.empty(steps, dtype=np.int64),
    }
    switch = {s: i for i, (s, _) in enumerate(entries)}
    active = 0
    for s in range(steps):
        if s in switch:
            active = switch[s]
            net.set_modes(entries[active][1])
        out["x"][s] = net.x[0, 1:]
        out["v"][s] = net.v[0, 1:]
        out["x_r"][s] = net.x[0, 0]
        out["dx_r"][s] = net.v[0, 0]
        out["X"][s] = net.targets()[0]
        out["b"][s] = net.phase_control()[0]
        out["mode_index"][s] = active
        if s + 1 < steps:
            net.step()
            if not net.check_finite()[0]:
                raise SimulationFailure(
                    f"CPG network diverged at step {s + 1} (dt = {params.dt}): "
                    "the state is no longer finite; reduce dt"
                )
    out["t"] = np.arange(steps)
    out["time"] = out["t"] * params.dt
    out["tau"] = np.float64(net.tau[0, 0])
    return out
