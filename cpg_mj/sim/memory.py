"""The memory a set of recordings needs, checked before any simulation starts.

A :class:`~cpg_mj.sim.recording.Recording` keeps, per control step, 27 float64 values
(time, torso pose and uprightness, hip and knee angles, foot forces and contacts, power,
network state, mode index), the joint positions (``nq``) and three values per actuator
(ctrl, power, squared force): ``8 (27 + nq + 3 nu) + 4`` bytes for a quadruped's four
feet. A run that would need more than :data:`MEMORY_FRACTION` of the machine's memory
is refused in one line naming the number, in well under a second.
"""

from __future__ import annotations

import os

from cpg_mj.util.errors import ParameterError

MEMORY_FRACTION = 0.75
"""Largest share of the machine's physical memory the recordings may take."""
FALLBACK_BYTES = 8 << 30
"""The memory assumed where the machine's cannot be read (8 GiB)."""


def bytes_per_step(model) -> int:
    """Bytes one control step of one recording takes."""
    return 8 * (27 + int(model.nq) + 3 * int(model.nu)) + 4


def machine_memory() -> int:
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):  # pragma: no cover - not POSIX
        return FALLBACK_BYTES


def check_recording_memory(runs: int, steps: int, model, limit: int | None = None) -> int:
    """Refuse ``runs`` recordings of ``steps`` control steps that would not fit.

    Returns the estimate (bytes). Raises :class:`ParameterError` (one line, in GB).
    """
    need = int(runs) * int(steps) * bytes_per_step(model)
    limit = int(MEMORY_FRACTION * machine_memory()) if limit is None else limit
    if need > limit:
        raise ParameterError(
            f"{runs} run(s) of {steps} control steps need about {need / 1e9:.1f} GB of memory for the "
            f"recordings (at most {limit / 1e9:.1f} GB here); ask for fewer seeds, modes or a shorter run")
    return need
