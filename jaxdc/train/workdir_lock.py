"""An exclusive lock on a training workdir, so that two runs never write into one folder at once.

`<workdir>/.lock` is held with `fcntl.flock` for the whole run and names its holder (host, process id,
start time) while held. The kernel drops a flock when its process ends, however it ends (SIGKILL, a
crash, a lost machine on a local disk), so a lock left by a dead run is never mistaken for a live one:
the next run takes it over and says so. A clean exit empties the file. The file itself is never
deleted: deleting it would let a third run lock a fresh file while a second still holds the old one.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import sys

from jaxdc.errors import ConfigError

LOCK_FILE = ".lock"


def _describe(holder: str) -> str:
    """'process 123 on host h, started T' from the file's JSON (the raw text if it is not ours)."""
    try:
        info = json.loads(holder)
        return f"process {info['pid']} on host {info['host']}, started {info['started']}"
    except (ValueError, KeyError, TypeError):
        return repr(holder[:80])


class WorkdirLock:
    """Context manager: holds `<workdir>/.lock` (module docstring) from `__enter__` to `__exit__`.

    A second holder is refused with a ConfigError naming the first one's process and host.
    """

    def __init__(self, workdir: str | os.PathLike):
        self.workdir = os.path.abspath(os.fspath(workdir))
        self.path = os.path.join(self.workdir, LOCK_FILE)
        self._fd: int | None = None

    def __enter__(self) -> WorkdirLock:
        os.makedirs(self.workdir, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace")
            os.close(fd)
            raise ConfigError(f"{self.workdir} is in use by another run ({_describe(holder)}): wait for it to end "
                              "or choose another train.workdir") from None
        previous = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        if previous:  # a holder that never released the lock: it died
            print(f"{self.workdir}: taking over the lock of a run that ended without releasing it "
                  f"({_describe(previous)})", file=sys.stderr)
        holder = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
