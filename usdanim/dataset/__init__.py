"""Whole datasets: every scan folder under a root built into its own stage on a Dask cluster (local or remote),
with a manifest per output for resuming, and a summary table of the run."""
