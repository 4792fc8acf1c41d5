"""Shared fixtures: the repository root (for world files and the CLI)."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def room() -> Path:
    """A small world with a spawn region."""
    return REPO / "worlds" / "examples" / "room.toml"
