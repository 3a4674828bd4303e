"""Ctrl-C and `kill` as a request to stop at a safe point, for the long-running commands (`train`, `poses`).

Inside `StopRequests()` a SIGINT or SIGTERM only records the signal; the work loop polls `requested`
between units of work (a train step, a pose task), saves what it has and raises
`jaxdc.errors.Interrupted`, which the command turns into exit code 128 + signal (130 for SIGINT, 143 for
SIGTERM) and one line naming what was saved. Signals reach only the main thread, so elsewhere (a test
runner's worker thread) the context manager leaves the handlers alone.
"""

from __future__ import annotations

import signal
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequests:
    """Context manager; `signum` is the first stop signal received (None while there was none)."""

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def _record(self, signum, frame) -> None:
        del frame
        if self.signum is None:
            self.signum = signum

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._record)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()
