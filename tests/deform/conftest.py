"""The demo's own rig (its head is what the demo's lattice squashes)."""

from __future__ import annotations

import pytest

from puppet.config import load
from puppet.rig.skeleton import Skeleton


@pytest.fixture(scope="session")
def skeleton() -> Skeleton:
    return load().skeleton()
