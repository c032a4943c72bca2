"""Serial sensor-board emulator on a pty, with garbage and disconnect injection."""
