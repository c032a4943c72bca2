"""Fixtures: CAN mocks with unique names, stopped after each test."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from mocks.can.server import CanMockOptions, CanNodeMock

_ids = itertools.count()


@pytest.fixture
def can_mock() -> Iterator[Callable[..., CanNodeMock]]:
    started: list[CanNodeMock] = []

    def start(**kwargs: Any) -> CanNodeMock:
        mock = CanNodeMock(f"can-test-{next(_ids)}", CanMockOptions(**kwargs))
        mock.start()
        started.append(mock)
        return mock

    yield start
    for mock in started:
        mock.stop()
