"""The one progress bar every long stage shows (collection, NeRF fits, augmentation jobs, training, eval).

A rich :class:`~rich.progress.Progress` with the task description, a bar, done/total, any extra
``{task.fields[...]}`` columns and the time remaining. It is disabled when the caller is quiet or when stderr
is not a terminal (CI logs, worker processes), so callers never branch on it.
"""

from __future__ import annotations

import sys

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


def progress_bar(quiet: bool = False, *fields: str, transient: bool = False) -> Progress:
    """A progress bar; add tasks with ``bar.add_task(description, total=n, **{field: ""})``.

    Args:
        quiet: no bar at all.
        fields: names of extra per-task text columns (e.g. ``"psnr"``), updated with ``bar.update(task, psnr=…)``.
        transient: erase the bar when it stops (for bars nested inside a stage's own output).
    """
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn()]
    columns += [TextColumn(f"{{task.fields[{name}]}}") for name in fields]
    columns.append(TimeRemainingColumn())
    return Progress(*columns, disable=quiet or not sys.stderr.isatty(), transient=transient)
