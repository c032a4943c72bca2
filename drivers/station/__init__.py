"""``driver = "station"``: another daemon's devices, over Zenoh."""
