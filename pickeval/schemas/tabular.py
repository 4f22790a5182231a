"""Results as tables: every report of the library face exports to Arrow and to polars.

A result type implements ``to_arrow`` (one row per source, model, metric, ...); ``to_polars`` is the
same table as a polars ``DataFrame``. Numbers stay numbers: a notebook or a scheduler reads them
without parsing the printed lines.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import polars as pl
    import pyarrow as pa


class Tabular(ABC):
    """A result that is a table."""

    __slots__ = ()

    @abstractmethod
    def to_arrow(self) -> pa.Table:
        """The result as an Arrow table."""

    def to_polars(self) -> pl.DataFrame:
        """The result as a polars ``DataFrame`` (the Arrow table, converted)."""
        import polars as pl  # a declared dependency, imported on use so that results stay cheap

        return pl.DataFrame(self.to_arrow())
