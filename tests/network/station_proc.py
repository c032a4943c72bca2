"""``python station_proc.py CONFIG [OFFSET_S]``: a station daemon in its own process.

The runner is the benchmark's (:mod:`puppet.benchmarks.network_station`): a
daemon on a clock offset by a known amount, until SIGTERM.
"""

from __future__ import annotations

import sys

from puppet.benchmarks.network_station import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
