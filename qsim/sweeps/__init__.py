"""Design sweeps: variants stacked in one array pass, resumable Parquet datasets, executors."""
