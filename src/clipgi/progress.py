"""Progress reporting for slow work (loading, converging GI, reference renders): a rich progress bar on
a terminal, silent otherwise (or when CLIPGI_QUIET=1)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def progress(description: str, total: int | None = None, enabled: bool | None = None):
    """``with progress("Converging GI", total=n) as advance: ... advance()``."""
    if enabled is None:
        enabled = sys.stderr.isatty() and os.environ.get("CLIPGI_QUIET") != "1"
    if not enabled:
        yield lambda n=1: None
        return
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)
