"""A carriage-return progress line on a terminal (detection, a bag's images, rendering)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A carriage-return progress line on a stream (a no-op when disabled).

    Callers enable it when the stream is a terminal (``sys.stderr.isatty()``):
    a log file gets the counts and timings from the log lines instead.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None, enabled: bool) -> None:
        self.total = total
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self._last = -1.0

    def update(self, done: int) -> None:
        """Show ``done`` of ``total`` (at most every 0.1 s, and at the end)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if done < self.total and now - self._last < 0.1:
            return
        self._last = now
        percent = 100.0 * done / max(self.total, 1)
        self.stream.write(f"\r{self.label}: {done}/{self.total} frames ({percent:3.0f} %)")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()
