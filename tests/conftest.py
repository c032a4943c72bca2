"""Shared fixtures: paths to the repo, its configs and the read-only shared data."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def shared_data() -> Path:
    path = SHARED / "data"
    if not path.exists():
        pytest.skip("../shared/data is not present")
    return path


# A shared 2-core machine makes wall-clock deadlines flaky; hypothesis still
# shrinks failures, it just does not time individual examples.
from hypothesis import settings as _settings  # noqa: E402

_settings.register_profile("puppet", deadline=None)
_settings.load_profile("puppet")
