"""Helpers for tests that start mocks: every mock started is stopped afterwards."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any


def mock_starter(mock_cls: Any, options_cls: Any, prefix: str) -> Iterator[Callable[..., Any]]:
    """For a pytest fixture: ``yield from mock_starter(Mock, MockOptions, "name")``.

    The fixture's value starts a mock from keyword options; all are stopped at teardown.
    """
    started: list[Any] = []
    counter = itertools.count()

    def start(**kwargs: Any) -> Any:
        mock = mock_cls(f"{prefix}-{next(counter)}", options_cls(**kwargs))
        mock.start()
        started.append(mock)
        return mock

    try:
        yield start
    finally:
        for mock in started:
            mock.stop()
