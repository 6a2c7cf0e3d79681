"""Progress reporting for long reference runs: a callback(done, total), or True for a rich progress bar."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

ProgressArg = Callable[[int, int], None] | bool | None


@contextmanager
def reporter(progress: ProgressArg, total: int, description: str) -> Iterator[Callable[[int], None]]:
    """Yields ``update(done)``; forwards it to the callback, a rich bar, or nowhere."""
    if progress is None or progress is False:
        yield lambda done: None
    elif progress is True:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                      TimeElapsedColumn(), TimeRemainingColumn(), transient=True) as bar:
            task = bar.add_task(description, total=total)
            yield lambda done: bar.update(task, completed=done)
    elif callable(progress):
        yield lambda done: progress(int(done), int(total))
    else:
        raise TypeError(f"progress must be None, a bool or a callable(done, total), got {type(progress).__name__}")
