"""Emulated CAN sensor nodes: an IMU, an encoder board, a CANopen node."""
