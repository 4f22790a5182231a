"""The ``pickeval`` command. Wiring only: every command delegates to its layer.

One module per group of commands registers on the one tree of ``_app``; exit codes (pickeval.errors):
0 success, 1 the work failed, 2 bad usage or configuration, 3 the lake is locked, 130 interrupted.
"""

from __future__ import annotations

from pickeval.cli import data, deep, demo, models, policy, reports
from pickeval.cli._app import app

__all__ = ["app", "main"]

_COMMAND_MODULES = (data, deep, demo, models, policy, reports)  # imported for their registrations


def main() -> None:
    app()
