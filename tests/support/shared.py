"""The ``shared/`` folder beside the checkout: the corpus of real logs and the published oracles.

CI always has it, so there a missing file fails the tests that need it (a moved or emptied folder must
not pass as a green run). Elsewhere, a checkout without it skips them, saying where it was looked for.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2].parent / "shared"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def require_shared(path: Path) -> Path:
    """``path`` (below `SHARED`) if it exists; else a failure in CI and a skip elsewhere."""
    if path.exists():
        return path
    reason = f"{path} not found (the shared/ folder beside the repository, which CI provides)"
    if in_ci():
        pytest.fail(reason)
    pytest.skip(reason)
