"""Transmission control unit: shift schedule, shift sequencing, open-loop and PID shift control."""
