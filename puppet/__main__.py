"""``python -m puppet …`` is the ``puppet`` command (when the script is not on PATH)."""

import sys

from puppet.cli import main

sys.exit(main())
