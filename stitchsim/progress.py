"""Progress of long commands: a redrawn bar on a terminal, plain rate-limited lines in a log.

On a terminal, ``ProgressBar`` redraws one line (``label [####----] 3/24  41.0s message``).
When the stream is not a terminal (``stitchsim demo 2> log``, a CI job, a pipe) it writes
plain lines instead, ``label: 3/24 (12 %) 41 s message``: the first update, then at most
one every ``interval_s`` (10 s), and the last state when the bar closes, so a log shows
that the command is alive without thousands of lines. No dependency: tqdm redraws with
carriage returns in logs too.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

#: Seconds between two progress lines when the stream is not a terminal.
LOG_INTERVAL_S = 10.0


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class ProgressBar:
    """``update(done, total, message)``: a bar on a terminal, rate-limited lines elsewhere.

    Args:
        label: what is running, e.g. ``block_10x10 [open-loop]``.
        stream: where to write (default ``sys.stderr``).
        enabled: False: silent (``--quiet``); None or True: show progress (a bar on a
            terminal, lines otherwise).
        width: bar width in characters (terminal only).
        interval_s: least time between two lines when the stream is not a terminal, s.
        clock: monotonic time in seconds (tests pass a fake one).
    """

    def __init__(self, label: str, stream: TextIO | None = None, enabled: bool | None = None,
                 width: int = 28, interval_s: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = True if enabled is None else bool(enabled)
        self.terminal = _is_terminal(self.stream)
        self.width = width
        self.interval_s = interval_s
        self.clock = clock
        self.start = clock()
        self._drawn = False
        self._last_line: float | None = None  # clock() of the last plain line
        self._pending: tuple[int, int, str] | None = None  # the last state not yet written

    def update(self, done: int, total: int, message: str = "") -> None:
        """Show the state: redraw the bar, or write a line if one is due.

        Args:
            done: units finished.
            total: units in all (at least ``done`` and 1 is used).
            message: text after the count.
        """
        if not self.enabled:
            return
        total = max(total, done, 1)
        now = self.clock()
        elapsed = now - self.start
        if self.terminal:
            filled = int(self.width * done / total)
            bar = "#" * filled + "-" * (self.width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {done}/{total} {elapsed:5.1f}s "
                              f"{message}\033[K")
            self.stream.flush()
            self._drawn = True
            return
        due = self._last_line is None or now - self._last_line >= self.interval_s
        if due or done >= total:
            self._write_line(done, total, message, elapsed)
            self._last_line = now
            self._pending = None
        else:
            self._pending = (done, total, message)

    def _write_line(self, done: int, total: int, message: str, elapsed: float) -> None:
        percent = 100.0 * done / total
        text = f"{self.label}: {done}/{total} ({percent:.0f} %) {elapsed:.0f} s"
        self.stream.write(f"{text} {message}".rstrip() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (terminal) or write the last state if it was not (log)."""
        if not self.enabled:
            return
        if self.terminal:
            if self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False
        elif self._pending is not None:
            self._write_line(*self._pending, self.clock() - self.start)
            self._pending = None

    def __call__(self, done: int, total: int, message: str = "") -> None:
        """``update(done, total, message)``: the bar is a progress callback."""
        self.update(done, total, message)

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
