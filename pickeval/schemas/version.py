"""Version of pickeval's on-disk formats (lake tables, manifests, feature sets)."""

from __future__ import annotations

from pickeval.errors import FormatVersionError

__all__ = ["FORMAT_VERSION", "FORMAT_VERSION_KEY", "FormatVersionError", "check_format_version"]

FORMAT_VERSION = 1
"""Bumped whenever a lake table changes incompatibly; every Parquet file records it in its metadata."""

FORMAT_VERSION_KEY = b"pickeval.format_version"


def check_format_version(found: int | str | bytes | None, *, where: str) -> None:
    """Raise a `FormatVersionError` with migration advice when `found` is not `FORMAT_VERSION`."""
    if isinstance(found, bytes):
        found = found.decode()
    if found is None:
        msg = (
            f"{where}: no {FORMAT_VERSION_KEY.decode()} in its metadata; it was not written by pickeval. "
            "Re-ingest the source logs into a new lake with `pickeval ingest`."
        )
        raise FormatVersionError(msg)
    if int(found) != FORMAT_VERSION:
        msg = (
            f"{where}: format_version {found}, this pickeval reads {FORMAT_VERSION}. "
            f"Re-ingest the source logs with `pickeval ingest --force`, or install the pickeval release "
            f"that wrote format_version {found}."
        )
        raise FormatVersionError(msg)
