"""cpg-mj: a MuJoCo testbed for the van der Pol CPG network of Tokiwa & Yamakawa.

Data flows one way: parameters (:mod:`cpg_mj.params`) -> network (:mod:`cpg_mj.cpg`)
-> modes and constraints (:mod:`cpg_mj.modes`, :mod:`cpg_mj.constraints`) -> leg mapping
-> simulation -> metrics -> scores -> reports.
"""

import os as _os

# Offscreen rendering through EGL (works on a CPU with Mesa) unless the user chose a backend.
# MuJoCo reads this when it is first imported, so it is set before any module imports it.
# An empty value counts as unset (MuJoCo would otherwise take "" as no backend at all).
if not _os.environ.get("MUJOCO_GL"):
    _os.environ["MUJOCO_GL"] = "egl"

# A backend that cannot load (MUJOCO_GL=osmesa without libOSMesa, an invalid value) must
# cost the videos only, not `import mujoco` and with it the physics: see _glguard.
from . import _glguard  # noqa: E402

_glguard.install()

__version__ = "0.1.0"
