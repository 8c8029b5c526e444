"""A small progress bar on stderr (long work shows progress; stdout stays for results)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Counts work done and redraws one line on stderr (on a terminal; elsewhere, a line per tenth done).

    Args:
        total: how much work there is.
        label: what is being done.
        stream: where to draw; stderr by default.
    """

    def __init__(self, total: int, label: str, *, stream: TextIO | None = None) -> None:
        self.total, self.label, self.done = max(int(total), 1), label, 0
        self.stream = stream or sys.stderr
        self.start = time.monotonic()
        self.live = bool(getattr(self.stream, "isatty", lambda: False)())
        self._logged_tenths = -1
        self._draw()

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done = min(self.total, self.done + n)
        self._draw(note)

    def close(self) -> None:
        if self.live:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self, note: str = "") -> None:
        width = 24
        filled = int(width * self.done / self.total)
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        eta_text = f"{eta:5.0f}s left" if self.done else "         "
        line = (f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
                f" {elapsed:5.1f}s {eta_text} {note}")
        if self.live:
            self.stream.write(f"\r{line}\x1b[K")
        else:  # a log file: one line per tenth of the work, not a carriage-return storm
            tenths = 10 * self.done // self.total
            if tenths == self._logged_tenths or not self.done:
                return
            self._logged_tenths = tenths
            self.stream.write(line.rstrip() + "\n")
        self.stream.flush()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
