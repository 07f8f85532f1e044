"""Closed-loop evaluations of the whole stack in the simulator."""
