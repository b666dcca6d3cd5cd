"""Closed-loop simulation: plants, sensors, references, faults, batch runs, metrics."""
