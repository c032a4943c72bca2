"""``puppet calibrate``: guided range capture, smoothing proposals and waldo zeroing.

capture (statistics of what was measured) → propose (calibrate, deadband,
smoothing, joint zero/direction) → writeback (the config file, comments kept);
flow drives the steps against the running devices, cli is the command.
"""
