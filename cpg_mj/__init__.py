"""cpg-mj: a MuJoCo testbed for the van der Pol CPG network of Tokiwa & Yamakawa.

Data flows one way: parameters (:mod:`cpg_mj.network.params`, :mod:`cpg_mj.selection.config`) -> network
(:mod:`cpg_mj.network.cpg`) -> modes and constraints (:mod:`cpg_mj.network.modes`,
:mod:`cpg_mj.network.constraints`) -> leg mapping (:mod:`cpg_mj.robots.legs`) -> simulation
(:mod:`cpg_mj.sim.simulation`, :mod:`cpg_mj.sim.recording`) -> metrics -> scores -> reports.

From Python::

    import cpg_mj
    results = cpg_mj.evaluate("quadruped", seconds=5, seeds=1)
    results.selected, results.table[0]
    cpg_mj.write_run(results, "results/my-run")
"""

import os as _os

# Offscreen rendering through EGL (works on a CPU with Mesa) unless the user chose a backend.
# MuJoCo reads this when it is first imported, so it is set before any module imports it.
# An empty value counts as unset (MuJoCo would otherwise take "" as no backend at all).
if not _os.environ.get("MUJOCO_GL"):
    _os.environ["MUJOCO_GL"] = "egl"

# A backend that cannot load (MUJOCO_GL=osmesa without libOSMesa, an invalid value) must
# cost the videos only, not `import mujoco` and with it the physics: see cpg_mj.util.glguard.
from cpg_mj.util import glguard  # noqa: E402

glguard.install()

from cpg_mj.api import evaluate, make_config, simulate, tune  # noqa: E402
from cpg_mj.metrics.measures import Metrics, compute_metrics  # noqa: E402
from cpg_mj.network.constraints import (  # noqa: E402
    PAPER_CONSTRAINTS,
    AllOf,
    Constraint,
    DistinctTargets,
    Fixed,
    Linear,
    SingleTarget,
    SumZero,
    enumerate_modes,
    load_constraints,
)
from cpg_mj.network.cpg import CPGNetwork, run_network  # noqa: E402
from cpg_mj.network.modes import NAMED_MODES, PAPER_MODES, TransitionMatrix, parse_mode  # noqa: E402
from cpg_mj.network.params import CPGParams  # noqa: E402
from cpg_mj.network.schedule import Schedule, parse_schedule  # noqa: E402
from cpg_mj.robots.builders import register_builder  # noqa: E402
from cpg_mj.robots.legs import LegMapping  # noqa: E402
from cpg_mj.robots.registry import REGISTRY, get_robot  # noqa: E402
from cpg_mj.robots.spec import RobotSpec  # noqa: E402
from cpg_mj.selection.config import KEYS, EvalConfig, apply, load_file, parse_set  # noqa: E402
from cpg_mj.selection.evaluation import Results  # noqa: E402
from cpg_mj.selection.scoring import Weights  # noqa: E402
from cpg_mj.sim.config import SimConfig  # noqa: E402
from cpg_mj.sim.recording import Recording  # noqa: E402
from cpg_mj.sim.simulation import Simulation  # noqa: E402
from cpg_mj.studies.drive import drive  # noqa: E402
from cpg_mj.studies.drive_config import DriveConfig, drive_config  # noqa: E402
from cpg_mj.studies.evaluate import run_evaluation  # noqa: E402
from cpg_mj.studies.gaits import Gait, GaitTable, read_gaits, write_gaits  # noqa: E402
from cpg_mj.studies.matched import MatchedConfig, run_matched, write_matched  # noqa: E402
from cpg_mj.studies.paper import dead_zone_study, steady_state  # noqa: E402
from cpg_mj.studies.paper import reproduce as reproduce_paper  # noqa: E402
from cpg_mj.studies.report import read_run, write_run  # noqa: E402
from cpg_mj.studies.transitions import run_transitions, write_transitions  # noqa: E402
from cpg_mj.studies.transitions_config import TransitionsConfig, transitions_config  # noqa: E402
from cpg_mj.studies.tune import write_tune  # noqa: E402
from cpg_mj.studies.tune_config import TuneConfig, tune_config  # noqa: E402
from cpg_mj.util.errors import CpgMjError, ModelError, ParameterError  # noqa: E402
from cpg_mj.util.version import VERSION as __version__  # noqa: E402

__all__ = [
    "register_builder",
    "evaluate", "simulate", "make_config", "write_run", "read_run", "run_evaluation", "Results",
    "EvalConfig", "SimConfig", "KEYS", "apply", "load_file", "parse_set",
    "TransitionsConfig", "transitions_config", "run_transitions", "write_transitions",
    "DriveConfig", "drive_config", "drive",
    "tune", "TuneConfig", "tune_config", "write_tune", "Gait", "GaitTable", "read_gaits", "write_gaits",
    "MatchedConfig", "run_matched", "write_matched",
    "CPGParams", "CPGNetwork", "run_network", "reproduce_paper", "dead_zone_study", "steady_state", "LegMapping", "Weights",
    "TransitionMatrix", "NAMED_MODES", "PAPER_MODES", "parse_mode", "Schedule", "parse_schedule",
    "Constraint", "Fixed", "SumZero", "SingleTarget", "DistinctTargets", "Linear", "AllOf",
    "PAPER_CONSTRAINTS", "enumerate_modes", "load_constraints",
    "RobotSpec", "REGISTRY", "get_robot", "Recording", "Simulation", "Metrics", "compute_metrics",
    "CpgMjError", "ParameterError", "ModelError", "__version__",
]
