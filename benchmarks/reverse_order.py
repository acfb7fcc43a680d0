"""A pytest plugin that runs the collected tests in reverse order (the last test first), to show that
no test's verdict depends on the tests before it in the same process.

``PYTHONPATH=benchmarks .venv/bin/python -m pytest -q -p no:xdist -p reverse_order`` (one process:
with pytest-xdist each worker would get its own order).
"""

from __future__ import annotations


def pytest_collection_modifyitems(session, config, items):
    """Reverse the collected tests in place (modules stay contiguous, so their fixtures are built once)."""
    items.reverse()
