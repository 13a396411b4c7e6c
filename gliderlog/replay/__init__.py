"""Replay: the deployment's results as MCAP (for Rerun and Foxglove)."""
