"""How the study scripts print: one Markdown table, a run's rows at a time, flushed as each
run is done (a study over several runs takes minutes)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path


def print_table(columns: list[str], runs: Iterable[str], rows: Callable[[Path], list[str]]):
    """The header of ``columns``, then ``rows(run)`` for each run folder in ``runs``."""
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for run in runs:
        for row in rows(Path(run)):
            print(row, flush=True)
