"""Dependencies that CI promises (``CI=true``, set by ``.ci/run``): headless Chromium, torch with
safetensors (the deep extra), Ray (the ray extra) and moto's S3 server (``moto[server]``, for the
lake on object storage).

Elsewhere a test that needs one skips when it is missing. In CI a missing one must fail the run, not
pass it green with a few skips: `pytest_runtest_makereport` (the suite's conftest uses it) turns a
skip whose reason names a promised dependency into a failure, and `missing_promised` lets one test
check them all up front.
"""

from __future__ import annotations

import importlib.util
import re
from typing import TYPE_CHECKING

import pytest

from pickeval.engine import ray_available
from tests.support.browser import chromium_path
from tests.support.s3 import moto_available
from tests.support.shared import in_ci

if TYPE_CHECKING:
    from collections.abc import Callable, Generator


def _importable(*modules: str) -> Callable[[], bool]:
    return lambda: all(importlib.util.find_spec(m) is not None for m in modules)


PROMISED: dict[str, tuple[Callable[[], bool], str]] = {
    "chromium": (lambda: chromium_path() is not None, "install the Debian package `chromium`"),
    "torch": (_importable("torch", "safetensors"), "pip install -e '.[deep]'"),
    "ray": (ray_available, "pip install -e '.[ray]'"),
    "moto": (moto_available, "pip install 'moto[server]'"),
}
"""Each promised dependency: whether it is here, and how to get it."""

_NAMED = {
    "chromium": re.compile(r"\bchrom(e|ium)\b", re.IGNORECASE),
    "torch": re.compile(r"\b(torch|safetensors)\b|extra `deep`", re.IGNORECASE),
    "ray": re.compile(r"\bray\b", re.IGNORECASE),
    "moto": re.compile(r"\bmoto\b", re.IGNORECASE),
}


def missing_promised() -> dict[str, str]:
    """The promised dependencies missing here, each with how to get it."""
    return {name: fix for name, (present, fix) in PROMISED.items() if not present()}


def promised_in(reason: str) -> str | None:
    """The promised dependency a skip reason is about, if any."""
    return next((name for name, pattern in _NAMED.items() if pattern.search(reason)), None)


def _skip_reason(report: pytest.TestReport | pytest.CollectReport) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:  # (file, line, "Skipped: reason")
        return str(longrepr[2])
    return str(longrepr)


def _failed_for_want(report: pytest.TestReport | pytest.CollectReport) -> None:
    """In CI, ``report`` of a skip for want of a promised dependency becomes a failure saying which."""
    if not (report.skipped and in_ci()) or hasattr(report, "wasxfail"):
        return
    reason = _skip_reason(report)
    name = promised_in(reason)
    if name is not None:
        report.outcome = "failed"
        report.longrepr = (
            f"CI=true promises {name}, but this skipped for want of it ({reason}): "
            f"{PROMISED[name][1]} (.ci/run does)"
        )


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(
    collector: pytest.Collector,
) -> Generator[None, pytest.CollectReport, pytest.CollectReport]:
    """A module that skips itself at import (``pytest.importorskip("torch")``)."""
    report = yield
    _failed_for_want(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    """A test skipped by a mark (``skipif``) or by ``pytest.skip`` / ``importorskip`` in its body."""
    report = yield
    _failed_for_want(report)
    return report
