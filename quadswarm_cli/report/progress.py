"""Progress of long work, always on stderr: a live rich display on a terminal,
plain lines otherwise, nothing when quiet. Results go to stdout (``console.py``).
"""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
)
from rich.text import Text

#: width of a console that is not a terminal (pipes, files): wide enough that no table
#: of quadswarm's is squeezed; text lines are never wrapped (soft wrap)
PIPE_WIDTH = 240


def _console(stderr: bool, quiet: bool = False) -> Console:
    c = Console(stderr=stderr, quiet=quiet, soft_wrap=True)
    if not c.is_terminal:
        c.width = PIPE_WIDTH
    return c


def stderr_console() -> Console:
    """The console for progress and errors (stderr)."""
    return _console(stderr=True)


def stdout_console(quiet: bool = False) -> Console:
    """The console for results (stdout); ``quiet`` prints nothing."""
    return _console(stderr=False, quiet=quiet)


class CountColumn(ProgressColumn):
    """``step 3/100`` (``step 3/?`` while the total is unknown)."""

    def __init__(self, unit: str, before: bool = True):
        super().__init__()
        self.unit, self.before = unit, before

    def render(self, task: Task) -> Text:
        total = "?" if task.total is None else f"{task.total:.0f}"
        count = f"{task.completed:.0f}/{total}"
        return Text(f"{self.unit} {count}" if self.before else f"{count} {self.unit}")


class EtaColumn(ProgressColumn):
    """``ETA 12 s`` from the mean time per completed unit (``ETA -`` before the first)."""

    def render(self, task: Task) -> Text:
        if task.total is None or not task.completed or task.elapsed is None:
            return Text("ETA -")
        left = task.elapsed / task.completed * max(task.total - task.completed, 0)
        return Text(f"ETA {left:.0f} s")


class LiveProgress:
    """Base of the progress displays: ``live`` (a rich bar on a terminal) or plain lines.

    Subclasses give the bar's columns and call :meth:`advance` or :meth:`line`.
    """

    def __init__(self, label: str, quiet: bool = False, console: Console | None = None):
        self.label = label
        self.quiet = quiet
        self.console = console or stderr_console()
        self.live = self.console.is_terminal and not quiet
        self._progress: Progress | None = None
        self._task: Any = None
        self._t0 = time.perf_counter()

    def columns(self) -> list[ProgressColumn]:  # pragma: no cover - overridden
        raise NotImplementedError

    def fields(self) -> dict[str, str]:
        """The extra task fields the columns read, with their initial values."""
        return {}

    def __enter__(self) -> LiveProgress:
        self._t0 = time.perf_counter()
        if self.live:
            self._progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                      *self.columns(), console=self.console)
            self._progress.__enter__()
            self._task = self._progress.add_task(self.label, total=None, **self.fields())
        return self

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self._t0

    def advance(self, completed: int, total: int | None, **fields: str) -> None:
        """Move the live bar (no-op off a terminal)."""
        if self._progress is not None:
            self._progress.update(self._task, completed=completed, total=total, **fields)

    def line(self, text: str, markup: bool = False) -> None:
        """A message: above the live bar, or a plain line; nothing when quiet."""
        if self.quiet:
            return
        console = self._progress.console if self._progress is not None else self.console
        console.print(text, highlight=False, markup=markup)


class StepProgress(LiveProgress):
    """``with StepProgress(label, quiet) as p: p.update(k, kf, best, evaluations, seconds)``.

    With ``optimizer=False`` only the step count, elapsed time and ETA are shown
    (``p.update(k, n)``). Off a terminal about 20 plain lines are printed per run.
    """

    def __init__(self, label: str, quiet: bool = False, console: Console | None = None,
                 optimizer: bool = True):
        super().__init__(label, quiet, console)
        self.optimizer = optimizer

    def columns(self) -> list[ProgressColumn]:
        extra = [TextColumn("best {task.fields[best]}"),
                 TextColumn("{task.fields[rate]} eval/s")] if self.optimizer else []
        return [CountColumn("step"), *extra, TimeElapsedColumn(), EtaColumn()]

    def fields(self) -> dict[str, str]:
        return {"best": "-", "rate": "-"}

    def update(self, k: int, kf: int, best: float = float("nan"), evaluations: int = 0,
               seconds: float | None = None) -> None:
        if seconds is None:
            seconds = self.seconds
        rate = f"{evaluations / seconds:,.0f}" if seconds > 0 else "-"
        if self.live:
            self.advance(k, kf, best=f"{best:.6g}", rate=rate)
            return
        every = max(1, kf // 20)
        if k == kf or k % every == 0:
            eta = seconds / max(k, 1) * (kf - k)
            opt = f"  best {best:.6g}  {rate} eval/s" if self.optimizer else ""
            self.line(f"{self.label}: step {k}/{kf}{opt}  elapsed {seconds:.1f} s  "
                      f"eta {eta:.1f} s")
