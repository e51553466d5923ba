"""Test tiers: `make check` runs the tests not marked slow (lint and unit tests; its time is in
the README); `make test` runs everything. Modules that build the book, execute notebooks or start
sandboxed kernels are slow as a whole. Fixtures shared by test modules are defined here."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.postgres import Cluster, PostgresMissingError, running_cluster

SLOW_MODULES = {"test_book.py", "test_derivations.py", "test_sandbox.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="module")
def postgres_cluster() -> Iterator[Cluster]:
    """A throw-away PostgreSQL server on a Unix socket for the test module (tests/postgres.py
    says how to use it); it fails, never skips, when PostgreSQL is not installed."""
    missing = None
    try:
        with running_cluster() as cluster:
            yield cluster
    except PostgresMissingError as error:
        missing = str(error)
    if missing is not None:
        pytest.fail(missing, pytrace=False)
