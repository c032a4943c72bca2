"""Takes: recording, reading, recovery, layered passes, re-solve and playback."""
