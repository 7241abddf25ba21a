"""Ctrl-C and SIGTERM end a run in seconds, with one line saying how to go on.

``run.py`` installs :func:`stop_on_signals`: the first SIGINT or SIGTERM is recorded, and inside
a pipeline (:func:`stoppable`) raised as :class:`Interrupted` (a ``KeyboardInterrupt``), so
every ``finally`` block runs (the run folder's lock released, collector workers shut down,
wandb closed). Outside one — Hydra composing a job's config, between the jobs of a multirun —
it is held: Hydra's own code is not made to raise at a random line (one of its config readers
then fails in its ``finally`` and prints that traceback instead), and the next pipeline to start
stops at once. The record outlives the exception: a library that turns it into another error
(TorchRL's collector does, while it starts its workers) or swallows it cannot make the run, or
the next job of a multirun, go on. :func:`end_interrupted` then prints the command that resumes
the run and exits with 128 + the signal number (130, 143).

Collector worker processes are started by :func:`start_workers`, with SIGINT blocked: a
terminal's Ctrl-C reaches every process of its group, and a worker killed by it mid-protocol
makes the collector raise or hang; they end when the run shuts them down instead. A stop signal
that comes while they start is held until all of them are up (a worker still starting when the
run ends finds its queues gone and prints their traceback), then the collector is shut down and
the run stops. SIGTERM still ends the workers at once (a cluster sends it to every process of
the job).
"""

from __future__ import annotations

import contextlib
import shlex
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from multiprocessing import resource_tracker
from typing import TypeVar

STOP_SIGNALS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
"""The signals that stop a run, with the handler Python starts with (replaced only if it is
still in place: a launcher's own handler, or SIGINT ignored by a shell's ``&``, is kept)."""

_received: list[int] = []
_raises: list[bool] = [False]  # the innermost block's rule: a stop signal raises, or is held


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached the run."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum, frame):
    _received.append(signum)
    if _raises[-1]:
        raise Interrupted(signum)


def stop_on_signals() -> None:
    """Make SIGINT and SIGTERM (``kill``, ``timeout``, a cluster's time limit or preemption)
    raise :class:`Interrupted`, unless a launcher has installed its own handler (kept) or runs
    the job off the main thread (where Python cannot install one)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum, default in STOP_SIGNALS.items():
        if signal.getsignal(signum) is default:
            signal.signal(signum, _stop)
    # Started now, before any worker: starting it unblocks SIGINT, so it must not first start
    # inside start_workers; once, here, no lock of its is taken again around workers.
    resource_tracker.ensure_running()
    # run.py blocks the stop signals while its libraries load: one that came is delivered now.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, set(STOP_SIGNALS))


@contextlib.contextmanager
def stoppable() -> Iterator[None]:
    """A block where a stop signal raises :class:`Interrupted` (at its start, if one came
    already); outside every such block, one is held (recorded only)."""
    if _received:
        raise Interrupted(_received[0])
    _raises.append(True)
    try:
        yield
    finally:
        _raises.pop()


def received() -> int | None:
    """The first stop signal this process received, or None."""
    return _received[0] if _received else None


Collector = TypeVar("Collector")


def start_workers(make_collector: Callable[[], Collector]) -> Collector:
    """``make_collector()``, a collector that starts worker processes, with SIGINT blocked in
    this thread (the workers inherit the mask and never see a terminal's Ctrl-C; one that comes
    meanwhile reaches another thread or waits: it is not lost) and any stop signal held until
    the collector is made. If one came, the collector is shut down and :class:`Interrupted`
    raised. multiprocessing's resource tracker must be running already
    (:func:`stop_on_signals` starts it): starting it unblocks SIGINT."""
    before = len(_received)
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    _raises.append(False)
    try:
        collector = make_collector()
    finally:
        _raises.pop()
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
    if len(_received) > before:
        collector.shutdown()
        raise Interrupted(_received[before])
    return collector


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
