"""CAN bus sensors through python-can: DBC, inline layouts and CANopen TPDOs."""
