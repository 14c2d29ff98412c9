from __future__ import annotations

import sys
from pathlib import Path
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fake_service import FakeServer  # noqa: E402


@pytest.fixture
def fake() -> Iterator[FakeServer]:
    """A fresh in-process fake ControlService on a free loopback port."""
    with FakeServer() as server:
        yield server
