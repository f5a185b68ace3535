"""tactile devices: Protocol and config in base.py, simulated implementation in sim.py."""
