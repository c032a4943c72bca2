"""``puppet calibrate``: guided range capture, smoothing proposals and waldo zeroing.

capture (statistics of what was measured) → propose (calibrate, deadband,
smoothing, joint zero/direction) → writeback (the config file, comments kept).
ranges and waldo are the guided steps, run against the config's devices
(session) through a terminal (terminal); cli is the command.
"""
