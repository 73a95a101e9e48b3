"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
MOVINGAI = DATA / "movingai"


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    """The MovingAI benchmark maps and scenarios shipped with the tests."""
    return MOVINGAI
