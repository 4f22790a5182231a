"""Time-ordered iteration over blocks (chunks) whose messages are only sorted per block, if at all.

Recorders write chunks in arrival order; chunks may overlap in time or come out of order (the corpus
has bags with unsorted chunks). Visiting blocks by their start time and holding back messages in a heap
until no later block can precede them yields log-time order while only the overlapping blocks are held.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator

T = TypeVar("T")


@dataclass(frozen=True)
class Block:
    """A readable unit: ``start_ns`` is the earliest log time in it, ``key`` what the loader needs."""

    start_ns: int
    end_ns: int
    key: int  # e.g. the byte offset of the chunk


class _Entry(Generic[T]):
    __slots__ = ("item", "seq", "time")

    def __init__(self, time: int, seq: int, item: T) -> None:
        self.time, self.seq, self.item = time, seq, item

    def __lt__(self, other: _Entry[T]) -> bool:
        return (self.time, self.seq) < (other.time, other.seq)


def in_time_order(
    blocks: Iterable[Block], load: Callable[[Block], Iterable[T]], time_of: Callable[[T], int]
) -> Iterator[T]:
    """Items of all blocks in time order (stable for equal times: file order)."""
    heap: list[_Entry[T]] = []
    seq = 0
    for block in sorted(blocks, key=lambda b: (b.start_ns, b.key)):
        while heap and heap[0].time < block.start_ns:
            yield heapq.heappop(heap).item
        for item in load(block):
            heapq.heappush(heap, _Entry(time_of(item), seq, item))
            seq += 1
    while heap:
        yield heapq.heappop(heap).item
