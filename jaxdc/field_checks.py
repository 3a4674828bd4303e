"""Range checks of config fields: each section's `problems()` lists what no run could use.

A problem reads `section.field=value: must be ...`, so the message names the field to fix. The checks
only reject values that are nonsense for every run (a negative learning rate, a fraction of 1 or more),
never merely unusual ones.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any


class FieldChecks:
    """Collects the problems of one config section (a dataclass instance) in `problems`."""

    def __init__(self, section: str, values: Any):
        self.section = section
        self.values = values
        self.problems: list[str] = []

    def require(self, name: str, ok: bool, requirement: str) -> None:
        """Records `section.name=value: requirement` unless `ok`."""
        if not ok:
            self.problems.append(f"{self.section}.{name}={getattr(self.values, name)!r}: {requirement}")

    def at_least(self, minimum: int, *names: str) -> None:
        for name in names:
            self.require(name, getattr(self.values, name) >= minimum, f"must be >= {minimum}")

    def positive(self, *names: str) -> None:
        """Finite and > 0."""
        for name in names:
            value = getattr(self.values, name)
            self.require(name, math.isfinite(value) and value > 0, "must be a finite number > 0")

    def non_negative(self, *names: str) -> None:
        """Finite and >= 0."""
        for name in names:
            value = getattr(self.values, name)
            self.require(name, math.isfinite(value) and value >= 0, "must be a finite number >= 0")

    def fraction(self, name: str, include_one: bool = False) -> None:
        """In [0, 1), or [0, 1] with include_one."""
        value = getattr(self.values, name)
        ok = 0.0 <= value <= 1.0 if include_one else 0.0 <= value < 1.0
        self.require(name, ok, "must lie in [0, 1]" if include_one else "must lie in [0, 1)")

    def one_of(self, name: str, options: Iterable) -> None:
        options = tuple(options)
        self.require(name, getattr(self.values, name) in options, f"must be one of {options}")
