"""Config-file helpers shared by the tests: write a TOML text, load it, or get its error."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from puppet.config import load
from puppet.errors import ConfigError


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(textwrap.dedent(text))
    return path


def error_of(tmp_path: Path, text: str) -> str:
    """The message of the ConfigError that loading ``text`` raises (fails when none)."""
    with pytest.raises(ConfigError) as info:
        load(write(tmp_path, text))
    return str(info.value)
