"""Ctrl-C and SIGTERM end a run in seconds, with one line saying how to go on.

``run.py`` installs :func:`stop_on_signals`: the first SIGINT or SIGTERM is recorded and raised
as :class:`Interrupted` (a ``KeyboardInterrupt``), so every ``finally`` block runs (the run
folder's lock released, collector workers shut down, wandb closed). The record outlives the
exception: a library that turns it into another error (TorchRL's collector does, while it
starts its workers) or swallows it cannot make the run, or the next job of a multirun, go on.
:func:`end_interrupted` then prints the command that resumes the run and exits with
128 + the signal number (130, 143).

Collector worker processes are started with SIGINT blocked (:func:`workers_ignore_ctrl_c`): a
terminal's Ctrl-C reaches every process of its group, and a worker killed by it mid-protocol
makes the collector raise or hang; they end when the run shuts them down instead. SIGTERM
still ends them at once (a cluster sends it to every process of the job).
"""

from __future__ import annotations

import contextlib
import shlex
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from multiprocessing import resource_tracker

STOP_SIGNALS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
"""The signals that stop a run, with the handler Python starts with (replaced only if it is
still in place: a launcher's own handler, or SIGINT ignored by a shell's ``&``, is kept)."""

_received: list[int] = []


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached the run."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum, frame):
    _received.append(signum)
    raise Interrupted(signum)


def stop_on_signals() -> None:
    """Make SIGINT and SIGTERM (``kill``, ``timeout``, a cluster's time limit or preemption)
    raise :class:`Interrupted`, unless a launcher has installed its own handler (kept) or runs
    the job off the main thread (where Python cannot install one)."""
    if threading.current_thread() is not threading.main_thread():
        return
    # Started now, before any worker: starting it unblocks SIGINT, so it must not first start
    # inside workers_ignore_ctrl_c; once, here, no lock of its is taken again around workers.
    resource_tracker.ensure_running()
    for signum, default in STOP_SIGNALS.items():
        if signal.getsignal(signum) is default:
            signal.signal(signum, _stop)


def received() -> int | None:
    """The first stop signal this process received, or None."""
    return _received[0] if _received else None


@contextlib.contextmanager
def workers_ignore_ctrl_c() -> Iterator[None]:
    """Block SIGINT in this thread while the block starts worker processes: they inherit the
    mask and never see a terminal's Ctrl-C. A SIGINT that comes meanwhile is delivered after
    the block (or to another thread of this process: it is not lost). multiprocessing's
    resource tracker must be running already (:func:`stop_on_signals` starts it): starting it
    unblocks SIGINT."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def resume_command(argv: Sequence[str], folder_key: str | None = None,
                   folder: str | None = None) -> str:
    """The command line that goes on with the run of ``argv``: the same arguments, the run
    folder named (``folder_key=folder``, unless the command names it or a ``resume_dir``), and
    ``resume=true`` in place of any ``resume=`` / ``overwrite=``."""
    def key(argument: str) -> str:
        return argument.split("=", 1)[0].lstrip("+~")

    args = [a for a in argv[1:] if key(a) not in ("resume", "overwrite")]
    if folder_key and not any(key(a) in (folder_key, "resume_dir") for a in args):
        args.append(f"{folder_key}={folder}")
    return "python " + shlex.join([argv[0], *args, "resume=true"])


def end_interrupted(resume: str) -> None:
    """Say which signal stopped the run and how to go on, then exit with 128 + its number."""
    signum = received()
    print(f"Stopped by {signal.Signals(signum).name}: the run folder is unlocked and keeps what "
          f"was done. Go on with: {resume}", file=sys.stderr, flush=True)
    raise SystemExit(128 + signum)
