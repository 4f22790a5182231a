"""The deep tests run torch on one thread: their tensors are tiny, and on a busy two-core machine
two threads mostly wait on each other (a tiny forward pass takes six times as long)."""

from __future__ import annotations

import contextlib

with contextlib.suppress(ImportError):  # without torch the test modules skip themselves
    import torch

    torch.set_num_threads(1)
