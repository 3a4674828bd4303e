"""The error types the `jaxdc` command turns into one-line messages and exit codes.

- `InputDataError`: bad input data (a missing or corrupt file, a wrong shape, NaN depth): exit 1.
- `ConfigError`: a config value or command-line argument that cannot be used: exit 2.
- `TrainingDiverged`: training stopped because too many consecutive steps were not finite: exit 1.
- `Interrupted`: SIGINT / SIGTERM arrived and the command stopped cleanly: exit 128 + signal (130 / 143).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterable


class InputDataError(ValueError):
    """Bad input: a missing or corrupt file, a wrong shape, NaN depth, a singular K, ...

    The message always names the offending file (or array) and the problem, e.g.
    ``void/data/seq0/image/1.png: truncated PNG (cv2.imread returned None)``.
    """

    def __init__(self, source: str | os.PathLike, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")


def refuse_existing(paths: Iterable[str | os.PathLike], instead: str = "another --out") -> None:
    """InputDataError naming the first of `paths` that exists: a command's outputs never replace a file
    unless it was given --overwrite (the caller checks that flag)."""
    for path in paths:
        if os.path.exists(path):
            raise InputDataError(path, f"exists already: choose {instead}, or pass --overwrite")


class ConfigError(ValueError):
    """A config file, config value or override that cannot be used; the message names the field."""


class TrainingDiverged(RuntimeError):
    """Training stopped after `train.max_nonfinite_steps` consecutive steps with a non-finite loss or gradient."""


class Interrupted(Exception):
    """The command was asked to stop by a signal and has saved its work; `exit_code` is 128 + the signal."""

    def __init__(self, signum: int, message: str):
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(f"{signal.Signals(signum).name}: {message}")
