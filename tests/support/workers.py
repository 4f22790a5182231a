"""How the suite's tests are dealt out to pytest-xdist's workers (``make test`` runs ``pytest -n auto
--dist loadgroup``; the suite's conftest uses `pytest_collection_modifyitems`).

- A test that needs Ray, Chromium or moto's S3 server (it says so in a ``skipif`` reason, as
  `tests.support.promised` reads them) joins that dependency's group: one worker runs them one after
  another, so two local Ray clusters or two browsers never start at once, and one S3 server serves all.
- A test that uses a module- or class-scoped fixture joins its module's group: the fixture is built by
  one worker, once, as it would be without xdist, and the module's tests run in their order.
- Under xdist, slow tests (``@pytest.mark.slow``) of no group go first, so that the last minutes of a
  run are not one worker on the demo while the other waits. A run without xdist keeps the files' order.

A test's own ``xdist_group`` mark stands.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest

from tests.support.promised import promised_in

if TYPE_CHECKING:
    from collections.abc import Iterator

SERIAL = ("ray", "chromium", "moto")
"""Promised dependencies whose tests run one at a time (torch's run side by side); moto's share the
run's one S3 server (`tests.support.s3`)."""


def _skip_reasons(item: pytest.Item) -> Iterator[str]:
    for mark in item.iter_markers("skipif"):
        reason = mark.kwargs.get("reason")
        if isinstance(reason, str):
            yield reason


def _module_scoped(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(
        definition.scope in ("module", "class")
        for definitions in info.name2fixturedefs.values()
        for definition in definitions
    )


def group_of(item: pytest.Item) -> str | None:
    """The xdist group ``item`` joins, if any."""
    for reason in _skip_reasons(item):
        name = promised_in(reason)
        if name in SERIAL:
            return name
    if _module_scoped(item):
        return item.nodeid.split("::", 1)[0]
    return None


def _first(item: pytest.Item) -> bool:
    return item.get_closest_marker("slow") is not None and item.get_closest_marker("xdist_group") is None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None and (group := group_of(item)) is not None:
            item.add_marker(pytest.mark.xdist_group(group))
    if os.environ.get("PYTEST_XDIST_WORKER"):  # every worker sorts alike: the scheduler needs one order
        items.sort(key=lambda item: not _first(item))  # stable: the rest keep their order
