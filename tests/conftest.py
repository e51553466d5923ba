"""Test tiers: `make check` runs the tests not marked slow (lint and unit tests; its time is in
the README); `make test` runs everything. Modules that build the book, execute notebooks or start
sandboxed kernels are slow as a whole; so are the few 50-digit sweeps of the reference over every
regime (marked in their modules). Fixtures shared by test modules are defined here.

Scheduling (`make test`: pytest-xdist, `--dist loadgroup --no-loadscope-reorder`): every module
is one xdist group, so it stays on one worker and its module-scoped fixtures run once; the
modules that read the session fixture ``batch`` (tests/batch.py) mark themselves
``xdist_group("batch")``, one group, so that one worker grades the batch once. The slow modules
are handed out first, the longest of them first (LONGEST_FIRST), so that the quick ones fill
the gaps at the end.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

# Before any test module imports nbformat: the package grader keeps jsonschema from compiling
# grammars for string formats nothing here validates (grader/__init__.py; seconds per process).
import grader  # noqa: F401
from tests.postgres import Cluster, PostgresMissingError, running_cluster

SLOW_MODULES = {"test_book.py", "test_derivations.py", "test_sandbox.py"}
BATCH_GROUP = "batch"  # the xdist group of the modules that read the fixture batch
# the longest modules (and the batch's group), longest first, as --durations measured them on
# a fresh clone (2026-12-20, idle, 902 tests: the batch's group, e2e, report and PostgreSQL,
# about 170-190 s; the hub in a browser 115-120 s; the adversarial batch 80-90 s; the book in
# Chromium 65 s; its interactive figures 50-60 s; the parallel module 60 s; the exchange and the
# sandbox about 30 s each; the load test 15-25 s). A module left out runs after these, so a new
# one of half a minute or more belongs here.
LONGEST_FIRST = (
    BATCH_GROUP,
    "test_hub.py",
    "test_grading_adversarial.py",
    "test_book.py",
    "test_book_figures.py",
    "test_grading_parallel.py",
    "test_grading_exchange.py",
    "test_sandbox.py",
    "test_grading_load.py",
    "test_assignments_release.py",
    "test_bench_smoke.py",
    "test_derivations.py",
)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.name))

    def rank(item: pytest.Item) -> tuple[bool, int]:
        group = item.get_closest_marker("xdist_group").args[0]
        order = LONGEST_FIRST.index(group) if group in LONGEST_FIRST else len(LONGEST_FIRST)
        return item.get_closest_marker("slow") is None, order

    items.sort(key=rank)  # stable: within a rank, the collection's order


@pytest.fixture(scope="session")
def batch(tmp_path_factory: pytest.TempPathFactory):
    """The sandboxed batch of every assignment (tests/batch.py), graded once per session."""
    from tests.batch import grade_batch

    return grade_batch(Path(tmp_path_factory.mktemp("batch")))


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
