"""One run per folder: ``run.lock``, held with ``flock``."""

from __future__ import annotations

import datetime
import errno
import fcntl
import json
import logging
import os
import socket
import sys
from pathlib import Path

from torchrl_adv.pipelines.runs.errors import RunError

log = logging.getLogger(__name__)


LOCK_NAME = "run.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """An exclusive lock on a run folder: ``run.lock`` names the holder (pid, host, start time,
    command) and is held with ``flock``, which ends with the process, also on ``kill -9``.

    A lock file nobody holds is a stale one (its run died without releasing it): it is taken
    over, with a warning. On a file system where ``flock`` does nothing, a lock naming a live
    process of this host is still refused.
    """

    def __init__(self, folder: str | os.PathLike):
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = None

    @staticmethod
    def _holder(fd: int) -> dict:
        try:
            return json.loads(os.pread(fd, 65536, 0).decode() or "{}")
        except (ValueError, OSError):
            return {}

    def _busy(self, holder: dict) -> RunError:
        who = (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, started "
               f"{holder.get('started', '?')}: {holder.get('command', '?')}")
        return RunError(
            f"{self.path.parent} is in use by another run ({who}). Two runs in one folder would "
            "mix their files: wait for it to end, or choose another folder "
            f"(hydra.run.dir=...). If that run is gone, delete {self.path}.")

    def acquire(self) -> None:
        """Take the lock, or raise :class:`RunError` naming the run that holds it."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                holder = self._holder(fd)
                os.close(fd)
                if error.errno in (errno.EAGAIN, errno.EACCES):
                    raise self._busy(holder) from None
                raise
            try:  # released (unlinked) by its holder between our open and flock: try again
                if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        previous = self._holder(fd)
        if previous:
            pid, host = previous.get("pid"), previous.get("host")
            if host == socket.gethostname() and isinstance(pid, int) and pid != os.getpid() \
                    and _pid_alive(pid):
                os.close(fd)
                raise self._busy(previous)
            log.warning("took over the stale lock %s: pid %s on %s, started %s, ended without "
                        "releasing it (killed?)", self.path, pid, host, previous.get("started"))
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": datetime.datetime.now().isoformat(timespec="seconds"),
              "command": " ".join(sys.argv)[:1000]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        """Delete the lock file and let go of it (nothing if not held)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None
