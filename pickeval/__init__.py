"""pickeval: logged deployment data of multi-suction robot pick cells."""

from __future__ import annotations

__version__ = "0.1.0"
