"""Studies built on runs: baselines, comparisons, phases, range, labels, estimates, performance, forward mode."""
