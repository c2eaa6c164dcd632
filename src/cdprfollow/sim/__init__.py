"""Truth: the simulated world (plants, sensors, surfaces, faults) and the loop."""
