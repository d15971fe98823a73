"""The paper's CPG network: parameters, the van der Pol network (RK4), modes, constraints, schedules, phase."""
