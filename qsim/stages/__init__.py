"""One module per physical stage, each pure functions over whole-cycle arrays."""
