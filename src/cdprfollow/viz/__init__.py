"""Viewers: MCAP logs for Foxglove, the live view, MuJoCo video."""
