"""Progress of long work on stderr: a tqdm bar on a terminal, plain lines elsewhere.

``enabled``: True draws tqdm's bar (a terminal); None draws it on a terminal and otherwise
writes a plain line every ``LINE_EVERY_S`` seconds (a log file, CI, a pipe: work of minutes is
never silent, and no carriage returns end up in a log); False writes nothing.
"""

from __future__ import annotations

import sys
import time as clock

LINE_EVERY_S = 5.0


class Progress:
    """``name: done/total unit, … left``; :meth:`advance` after each unit of work (or
    :meth:`update_to` with the count done), :meth:`close` at the end."""

    def __init__(self, total: int, name: str, enabled: bool | None, unit: str = "runs", announce: bool = True):
        """``announce``: in plain lines, say the total at the start and the count at the end
        (a sweep); without it only work that lasts writes lines (a run)."""
        self.total, self.name, self.unit, self.announce = total, name, unit, announce
        terminal = sys.stderr.isatty() if enabled is None else enabled
        self.lines = enabled is None and not terminal
        self.done = 0
        self.started = self._last_line = clock.perf_counter()
        self.bar = None
        if terminal:  # tqdm imported here: a run into a log never needs it
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=name, unit=f" {unit}", file=sys.stderr, mininterval=0.5,
                            dynamic_ncols=True)
        if self.lines and total and announce:
            self._write(f"{name}: {total} {unit} to go")

    def advance(self, count: int = 1) -> None:
        self.update_to(self.done + count)

    def update_to(self, done: int) -> None:
        step, self.done = done - self.done, done
        if self.bar is not None:
            self.bar.update(step)
            if self.done >= self.total:
                self.close()
        elif self.lines:
            now = clock.perf_counter()
            last = self.done >= self.total and (self.announce or now - self.started >= LINE_EVERY_S)
            if now - self._last_line >= LINE_EVERY_S or last:
                self._last_line = now
                self._write(self.line(now - self.started))

    def line(self, elapsed: float) -> str:
        """``name: 40/125 runs, 12.3 s left`` (at the mean rate so far)."""
        rate = self.done / elapsed if elapsed > 0 and self.done else None
        left = (self.total - self.done) / rate if rate else float("nan")
        return f"{self.name}: {self.done}/{self.total} {self.unit}, {left:6.1f} s left"

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    @staticmethod
    def _write(text: str) -> None:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()
