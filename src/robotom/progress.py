"""Progress reporting for the command line.

The library reports progress through a callback ``progress(phase, done,
total)``; it never prints. :class:`TerminalProgress` is the callback the
command line passes: a one-line bar on standard error when that is a
terminal, nothing at all otherwise (so logs stay quiet).
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

#: ``progress(phase, done, total)``: how the library reports progress
Progress = Callable[[str, int, int], None]


class TerminalProgress:
    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.start = time.monotonic()
        self._last = ""

    def __call__(self, phase: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        filled = int(round(frac * self.width))
        elapsed = time.monotonic() - self.start
        eta = f"  ~{elapsed / done * (total - done):.0f}s left" if 0 < done < total else ""
        line = f"\r{phase:<13} [{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}  {elapsed:6.1f}s{eta}   "
        if line != self._last:
            self.stream.write(line)
            self.stream.flush()
            self._last = line

    def close(self) -> None:
        if self.enabled and self._last:
            self.stream.write("\n")
            self.stream.flush()
            self._last = ""
