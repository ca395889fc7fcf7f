"""Clutch/band torque estimators from what a TCU measures (speeds, its own commands)."""
