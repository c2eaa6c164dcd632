"""Studies: scenarios, experiments, logs, metrics, reports, sweeps, replay."""
