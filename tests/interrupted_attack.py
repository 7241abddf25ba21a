"""``python run.py ...`` killed with SIGKILL at a chosen moment: the child process of the
fault-injection test in ``test_reliability.py`` (test code only; the pipelines know nothing of it).

    python tests/interrupted_attack.py MOMENT N [run.py overrides ...]

kills itself at the N-th time (counted in this process) that MOMENT comes:

* ``logged``: a metrics row is logged, its checkpoint not yet written;
* ``checkpoint-write``: ``checkpoint.pt`` is half written (the one before it already moved to
  ``checkpoint.prev.pt``);
* ``checkpointed``: a checkpoint is written, the next batch not yet collected;
* ``final-save``: the trained policy (``adversary.pt``) is half written;
* ``final-score``: the final score of the trained adversary is being played;
* ``none``: never.

Every metrics row is announced on stdout as ``ROW <frames>``, so that the test can also kill the
run from outside at a moment of its choosing.
"""

from __future__ import annotations

import io
import os
import runpy
import signal
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import torch  # noqa: E402

from torchrl_adv.modules import atomic_write  # noqa: E402
from torchrl_adv.pipelines import runs, score  # noqa: E402
from torchrl_adv.pipelines.runs import checkpoints  # noqa: E402
from torchrl_adv.pipelines.training import logging_utils, ppo  # noqa: E402

MOMENT, TARGET = sys.argv[1], int(sys.argv[2])
seen: dict[str, int] = {}


def comes(moment: str) -> bool:
    """Count ``moment``; True at the occurrence where this process is to die."""
    seen[moment] = seen.get(moment, 0) + 1
    return moment == MOMENT and seen[moment] == TARGET


def die() -> None:
    sys.stdout.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def die_half_written(path, payload: bytes) -> None:
    with atomic_write(path) as partial:
        partial.write(payload[: len(payload) // 2])
        partial.flush()
        die()


def wrap(owner, name: str, around) -> None:
    original = getattr(owner, name)
    setattr(owner, name, lambda *args, **kwargs: around(original, *args, **kwargs))


def log_row(original, logger, row):
    original(logger, row)
    print(f"ROW {row['frames']}", flush=True)
    if comes("logged"):
        die()


def write_checkpoint(original, state, path):
    if comes("checkpoint-write"):
        buffer = io.BytesIO()
        torch.save(state, buffer)
        die_half_written(path, buffer.getvalue())
    return original(state, path)


def save_checkpoint(original, state, folder):
    path = original(state, folder)
    if comes("checkpointed"):
        die()
    return path


def save_policy(original, path, network, meta=None):
    if comes("final-save"):
        die_half_written(path, b"\0" * 4096)
    return original(path, network, meta)


def score_pairing(original, *args, **kwargs):
    if comes("final-score"):
        die()
    return original(*args, **kwargs)


wrap(logging_utils.RunLogger, "log", log_row)
wrap(checkpoints, "atomic_save", write_checkpoint)  # where save_checkpoint finds it
wrap(runs, "save_checkpoint", save_checkpoint)
wrap(ppo, "save_policy", save_policy)
wrap(score, "score_pairing", score_pairing)

if __name__ == "__main__":
    sys.argv = [str(REPO / "run.py"), *sys.argv[3:]]
    runpy.run_path(sys.argv[0], run_name="__main__")
