"""Studies built on the evaluation: scenarios, speed range, transitions, drive, the paper, the run report."""
