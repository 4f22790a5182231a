"""The 9 semantic classes of items that the perception segments report."""

from __future__ import annotations

from pickeval.errors import ConfigError

SEMANTIC_CLASSES: tuple[str, ...] = (
    "box",
    "envelope",
    "poly_bag",
    "bottle",
    "cylinder",
    "book",
    "plush",
    "transparent",
    "irregular",
)
"""Index i is the ``semantic_class`` value of a ``Segment``; semantic maps use i + 1 (0 = background)."""

CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(SEMANTIC_CLASSES)}


def class_index(name: str) -> int:
    try:
        return CLASS_INDEX[name]
    except KeyError as err:
        msg = f"unknown semantic class {name!r}; known classes: {', '.join(SEMANTIC_CLASSES)}"
        raise ConfigError(msg) from err
