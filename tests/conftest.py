"""Test tiers: `make check` runs the tests not marked slow (lint and unit tests, under 90 s);
`make test` runs everything. Modules that build the book, execute notebooks or start sandboxed
kernels are slow as a whole."""

from __future__ import annotations

import pytest

SLOW_MODULES = {"test_book.py", "test_derivations.py", "test_sandbox.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
