"""Suite-wide collection order."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The slow tests (a whole ``make all``) first, the rest in their order: under ``make
    test``'s two workers one of them starts the longest test while the other works through
    the rest, instead of both waiting for it at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
