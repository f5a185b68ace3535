"""Robot cell hardware: device Protocols, simulated implementations and the Cell that composes them."""
