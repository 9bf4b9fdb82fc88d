"""Pieces shared by the console scripts."""

from __future__ import annotations

import argparse
import sys
import time

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports bad input as one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


class TerminalProgress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal.

    Attributes:
        label: Text before the bar.
        interval_s: Minimum wall time between redraws.
    """

    def __init__(self, label: str, interval_s: float = 0.2) -> None:
        self.label: str = label
        self.interval_s: float = interval_s
        self._enabled = sys.stderr.isatty()
        self._last = 0.0
        self._started = time.perf_counter()

    def __call__(self, step: int, total: int) -> None:
        if not self._enabled:
            return
        now = time.perf_counter()
        if step < total and now - self._last < self.interval_s:
            return
        self._last = now
        fraction = step / max(total, 1)
        bar = "#" * int(30 * fraction)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * fraction:5.1f}% {now - self._started:6.1f} s")
        if step >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()
