"""A rich progress bar over simulated scenes."""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator


@contextmanager
def scene_progress(total: int) -> Iterator[Callable[[Any, Any], None]]:
    """Yields ``advance(config, scene)``, to be called once per simulated scene."""
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=True,
    ) as progress:
        task = progress.add_task("simulate", total=total)

        def advance(config: Any, _scene: Any) -> None:
            progress.update(task, advance=1, description=f"simulate {config.cell_id}")

        yield advance
