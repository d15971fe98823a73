"""Numba compilation of the per-step kernels, when Numba is installed.

:func:`compiled` returns a function compiled with Numba, or None when Numba cannot be
imported or is turned off (``CPG_MJ_JIT=0`` in the environment); callers then run their
numpy reference code. Kernels are compiled without fast-math (so without fused
multiply-adds or reassociation): each performs the floating-point operations of its
numpy reference in the same order and gives the same numbers bit for bit, which their
tests check. Transcendental functions (``cos``, ``arctan2``, ``hypot``) stay in numpy in
both paths, so the two never depend on which maths library computes them.

Compiled functions are cached on disk by Numba (``NUMBA_CACHE_DIR``, else beside the
module or in the user's cache folder): the first run on a machine compiles for a few
seconds, later ones load the cache.
"""

from __future__ import annotations

import functools
import os


def enabled() -> bool:
    """Whether kernels are compiled: Numba imports and ``CPG_MJ_JIT`` is not ``0``."""
    if os.environ.get("CPG_MJ_JIT", "1").strip() == "0":
        return False
    try:
        import numba  # noqa: F401
    except Exception:  # noqa: BLE001 - no Numba (or a broken one): numpy does the work
        return False
    return True


@functools.lru_cache(maxsize=None)
def compiled(fn):
    """``fn`` compiled (cached on disk, no fast-math, releasing the GIL), or None."""
    if not enabled():
        return None
    import numba

    return numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)(fn)
