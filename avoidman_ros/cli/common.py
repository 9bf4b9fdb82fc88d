"""Pieces shared by the console scripts."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from avoidman_ros.core.configuration import MAXIMUM_SEED, ConfigurationError

if TYPE_CHECKING:
    from avoidman_ros.core.scenario import Scenario

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports bad input as one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def parse_seed(text: str) -> int:
    """argparse type of ``--seed``: an integer in 0..:data:`MAXIMUM_SEED`.

    Raises:
        argparse.ArgumentTypeError: Not an integer, or out of range (argparse adds the option name).
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer in 0..{MAXIMUM_SEED}, got {text!r}") from None
    if not 0 <= value <= MAXIMUM_SEED:
        raise argparse.ArgumentTypeError(f"expected an integer in 0..{MAXIMUM_SEED}, got {value}")
    return value


def parse_positive_seconds(text: str) -> float:
    """argparse type of a duration in s: a finite number > 0 (``nan`` would disable every timeout).

    Raises:
        argparse.ArgumentTypeError: Not a number, not finite, or not > 0.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return value


def check_output_file(parser: argparse.ArgumentParser, option: str, path: str) -> None:
    """Fail now, not after a long run, when ``path`` cannot be written as a file.

    Exits through ``parser.error`` (one line, status 2) when ``path`` is a directory or its
    directory does not exist or is not writable.
    """
    if os.path.isdir(path):
        parser.error(f"{option} {path}: expected a file path, got a directory")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory) or not os.access(directory, os.W_OK):
        parser.error(f"{option} {path}: expected a writable directory, but {directory} does not exist or is not writable")


def check_creatable(parser: argparse.ArgumentParser, option: str, path: str | os.PathLike) -> None:
    """Fail (one line, status 2) unless ``path`` could be created; creates nothing itself.

    The nearest existing ancestor of ``path`` must be a writable directory (missing directories
    in between are created by the caller once every check has passed).
    """
    ancestor = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(ancestor):
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        parser.error(f"{option} {path}: expected a path below a directory, but {ancestor} is a file")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        parser.error(f"{option} {path}: expected a writable directory, but {ancestor} is not writable")


def load_scenario_or_exit(parser: argparse.ArgumentParser, name_or_path: str, overrides: Sequence[str]) -> Scenario:
    """``load_scenario``, or one line and status 2 through ``parser.error`` on a bad scenario.

    A :class:`ConfigurationError` already names file, key and expectation; any other
    ``ValueError`` from deeper down is prefixed with the scenario so the line still says where.
    """
    # Imported here: the analyzer shares this module and must start without pinocchio.
    from avoidman_ros.core.scenario import load_scenario

    try:
        return load_scenario(name_or_path, overrides)
    except ConfigurationError as error:
        parser.error(str(error))
    except ValueError as error:
        parser.error(f"{name_or_path}: {error}")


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
