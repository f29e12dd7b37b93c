"""The one progress display of every command that can run long: a rich bar on stderr when stderr is a
terminal, and either way one closing summary line on stderr per stage ("train MLP_gap: 150/150
epochs in 12.3 s, loss 0.4123"). Nothing goes to stdout, so a command's output stays parseable.

    with progress("train MLP_gap", total=epochs, unit="epochs") as bar:
        train(..., on_epoch=lambda ep, n, loss: bar.update(ep, n, info=f"loss {loss:.4f}"))

Library functions report progress through callbacks: (done, total) fits `bar.update`, and
(stage, done, total) of a multi-stage job fits `bar.stage`, which closes the previous stage.
rich is imported only when a bar is drawn.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import Any


class Bar:
    """One stage at a time: its description, done/total, an info text and the time since it began."""

    def __init__(self, description: str, total: int | None, unit: str, draw: bool) -> None:
        self._rich: Any = None
        self._task: Any = None
        if draw:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._rich = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                  TextColumn("{task.fields[info]}"), console=Console(stderr=True), transient=True)
            self._rich.start()
        self._begin(description, total, unit)

    def _begin(self, description: str, total: int | None, unit: str) -> None:
        self.description, self.total, self.unit = description, total, unit
        self.completed, self.info, self.t0 = 0, "", time.perf_counter()
        if self._rich is not None:
            if self._task is not None:
                self._rich.remove_task(self._task)
            self._task = self._rich.add_task(description, total=total, info="")

    def update(self, completed: int | None = None, total: int | None = None, info: str | None = None,
               advance: int = 0) -> None:
        """Set what is done (or advance it), the total when it becomes known, and the info text."""
        if completed is not None:
            self.completed = completed
        self.completed += advance
        if total is not None:
            self.total = total
        if info is not None:
            self.info = info
        if self._rich is not None:
            self._rich.update(self._task, completed=self.completed, total=self.total, info=self.info)

    def advance(self, n: int = 1, info: str | None = None) -> None:
        self.update(advance=n, info=info)

    def stage(self, description: str, done: int, total: int | None = None, unit: str | None = None) -> None:
        """Callback (stage, done, total): a new description closes the running stage with its line
        (a stage with nothing done yet is only renamed)."""
        if description != self.description:
            if self.completed:
                self.summary()
            self._begin(description, total, self.unit if unit is None else unit)
        self.update(done, total)

    def summary(self) -> None:
        """The closing line of the running stage on stderr."""
        count = f"{self.completed}/{self.total}" if self.total is not None else f"{self.completed}"
        unit = f" {self.unit}" if self.unit else ""
        info = f", {self.info}" if self.info else ""
        self._print(f"{self.description}: {count}{unit} in {time.perf_counter() - self.t0:.1f} s{info}")

    def _print(self, line: str) -> None:
        if self._rich is not None:
            self._rich.console.print(line, markup=False, highlight=False, soft_wrap=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self, ok: bool) -> None:
        if ok:
            self.summary()
        if self._rich is not None:
            self._rich.stop()


@contextlib.contextmanager
def progress(description: str, total: int | None = None, unit: str = "", *, bar: bool = True) -> Iterator[Bar]:
    """A progress display for the block: a bar while it runs (when `bar` and stderr is a terminal) and
    the closing summary line when it ends without an exception."""
    b = Bar(description, total, unit, draw=bar and sys.stderr.isatty())
    try:
        yield b
    except BaseException:
        b.close(ok=False)
        raise
    b.close(ok=True)
