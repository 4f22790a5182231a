"""``python -m pickeval.cli``."""

from __future__ import annotations

from pickeval.cli import main

main()
