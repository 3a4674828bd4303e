"""The one error type for bad input data, so callers can catch it and users see file + problem."""

from __future__ import annotations

import os


class InputDataError(ValueError):
    """Bad input: a missing or corrupt file, a wrong shape, NaN depth, a singular K, ...

    The message always names the offending file (or array) and the problem, e.g.
    ``void/data/seq0/image/1.png: truncated PNG (cv2.imread returned None)``.
    """

    def __init__(self, source: str | os.PathLike, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")
