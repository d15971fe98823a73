"""cpg-mj: a MuJoCo testbed for the van der Pol CPG network of Tokiwa & Yamakawa.

Data flows one way: parameters (:mod:`cpg_mj.params`) -> network (:mod:`cpg_mj.cpg`)
-> modes and constraints (:mod:`cpg_mj.modes`, :mod:`cpg_mj.constraints`) -> leg mapping
-> simulation -> metrics -> scores -> reports.
"""

__version__ = "0.1.0"
