"""Files in and out: vehicle files and their schema, bundled data, cycles' CSV, trips, routes, outputs."""
