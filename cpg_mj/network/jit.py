"""The network's RK4 loop compiled with Numba, when Numba is installed.

A batch of 32 networks costs numpy about a microsecond per array operation and some 300
operations per control step, whatever the batch size: as much as a fifth of the physics
a control step asks of MuJoCo. The same loop compiled runs in a few microseconds.

:func:`kernel` returns the compiled function, or None when Numba cannot be imported, is
turned off (``CPG_MJ_JIT=0`` in the environment), or the network uses a dead-zone
reading the kernel does not implement (only ``upper``, the default, and ``none``).
The kernel performs every floating-point operation of :meth:`CPGNetwork._rk4
<cpg_mj.network.cpg.CPGNetwork._rk4>` in the same order, without fast-math or fused
multiply-adds, so both give the same numbers bit for bit (``tests/test_network_jit.py``).

Compilation and its switch are :mod:`cpg_mj.util.jit`'s.
"""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.util import jit

ZONES = {"none": 0, "upper": 1}
"""Dead-zone readings the kernel implements, and their codes."""


def kernel(dead_zone: str):
    """The compiled RK4 loop for ``dead_zone``, or None (see the module docstring)."""
    if dead_zone not in ZONES:
        return None
    return jit.compiled(_rk4)


def _rk4(x, v, h, nsteps, c1, c2tau, k, width, A2, eps2, B2, B, zone, xs_out, vs_out, finite_out):  # pragma: no cover
    """``nsteps`` RK4 steps of every network, in place on ``x`` and ``v`` (batch, n + 1).

    Per-network parameters are columns (batch, 1); ``c1``, ``c2tau`` are (batch, n).
    With ``T = finite_out.shape[1] > 0`` it does that ``T`` times, each time first storing
    the CPG outputs and derivatives (``x[:, 1:]``, ``v[:, 1:]``) in ``xs_out[t]``,
    ``vs_out[t]`` (T, batch, n) and after it whether the network is finite in
    ``finite_out[:, t]``: a chunk of control steps in one call. (Compiled.)
    """
    nb, m = x.shape
    n = m - 1
    T = finite_out.shape[1]
    xs = np.empty((4, m))
    vs = np.empty((4, m))
    acc = np.empty((4, m))
    for i in range(nb):
        hi = h[i, 0]
        hh = 0.5 * hi
        h6 = hi / 6
        ki, wi, a2i, e2i, b2i, bi = k[i, 0], width[i, 0], A2[i, 0], eps2[i, 0], B2[i, 0], B[i, 0]
        for t in range(max(T, 1)):
            if T > 0:
                for j in range(n):
                    xs_out[t, i, j] = x[i, j + 1]
                    vs_out[t, i, j] = v[i, j + 1]
            for _ in range(nsteps):
                for s in range(4):
                    # the stage's state: x, then x + hh v1, x + hh v2, x + h v3
                    for j in range(m):
                        if s == 0:
                            xs[0, j] = x[i, j]
                            vs[0, j] = v[i, j]
                        elif s < 3:
                            xs[s, j] = x[i, j] + hh * vs[s - 1, j]
                            vs[s, j] = v[i, j] + hh * acc[s - 1, j]
                        else:
                            xs[3, j] = x[i, j] + hi * vs[2, j]
                            vs[3, j] = v[i, j] + hi * acc[2, j]
                    xr = xs[s, 0]
                    vr = vs[s, 0]
                    for j in range(m):
                        xj = xs[s, j]
                        acc[s, j] = e2i * (a2i - xj * xj) * vs[s, j]
                    acc[s, 0] = acc[s, 0] - b2i * xr
                    for j in range(n):
                        b = ki * (xs[s, j + 1] - (c1[i, j] * xr + c2tau[i, j] * vr))
                        if zone == 1:
                            b = b * (1.0 if b > wi else 0.0)
                        f = bi + b
                        acc[s, j + 1] = acc[s, j + 1] - f * f * xs[s, j + 1]
                for j in range(m):
                    x[i, j] = x[i, j] + h6 * (((vs[0, j] + 2 * vs[1, j]) + 2 * vs[2, j]) + vs[3, j])
                    v[i, j] = v[i, j] + h6 * (((acc[0, j] + 2 * acc[1, j]) + 2 * acc[2, j]) + acc[3, j])
            if T > 0:
                ok = True
                for j in range(m):
                    ok = ok and math.isfinite(x[i, j]) and math.isfinite(v[i, j])
                finite_out[i, t] = ok
