"""The run's data and its sequencing: cycles, intervals, flows, the chain, the audit, feasibility, results."""
