"""Battery pack models (rint, rc, kibam) and fitting them to cycler logs."""
