"""Surrogate physics shared by every simulated device of one cell."""
