"""A module of this checkout started in a process of its own, with the checkout first on its path
(a writer on "another machine", a second run of the CLI), its output piped back."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def start_module(module: str, *args: str) -> subprocess.Popen[bytes]:
    """``python -m MODULE ARGS`` started in the checkout, stdout and stderr piped."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
