"""Training checkpoints: written atomically beside the previous one, read back with the
previous one as the fallback."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import torch

from torchrl_adv.modules import atomic_save
from torchrl_adv.modules.checkpoints import DiskFullError, first_non_finite
from torchrl_adv.pipelines.runs.errors import ResumableError, RunError

log = logging.getLogger(__name__)


CHECKPOINT, PREVIOUS_CHECKPOINT = "checkpoint.pt", "checkpoint.prev.pt"


def save_checkpoint(state: dict, folder: str | os.PathLike) -> Path:
    """Write ``state`` as ``folder/checkpoint.pt`` atomically, the one it replaces kept as
    ``checkpoint.prev.pt``: whenever the process dies, one of the two is whole.
    A full disk or a file-size limit puts the previous checkpoint back and raises a
    :class:`ResumableError` saying so."""
    folder = Path(folder)
    current, previous = folder / CHECKPOINT, folder / PREVIOUS_CHECKPOINT
    if current.exists():
        os.replace(current, previous)
    try:
        return atomic_save(state, current)
    except DiskFullError as error:
        if previous.exists():
            os.replace(previous, current)
        kept = (f"the previous checkpoint is intact ({current})" if current.exists()
                else "no checkpoint was written before this one")
        reason = error.__cause__.strerror   # the OSError that atomic_save turned into this one
        raise ResumableError(f"could not write checkpoint {current}: the disk is full or a "
                             f"file-size limit was hit ({reason}); {kept}. Free space "
                             "and resume with:") from None


def _load(path: Path) -> dict:
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or "frames" not in state or "network" not in state:
        raise ValueError("not a training checkpoint of this project")
    bad = first_non_finite(state["network"])
    if bad is not None:
        raise ValueError(f"its network holds non-finite weights: {bad}")
    return state


def read_checkpoint(folder: str | os.PathLike) -> dict | None:
    """The training checkpoint of a run folder (on the CPU), None if it has none.

    ``checkpoint.pt`` if it is readable; otherwise ``checkpoint.prev.pt`` (one batch older),
    with a warning, the damaged file kept as ``checkpoint.pt.corrupt``. A :class:`RunError`
    names the files and the ways out if neither can be read.
    """
    folder = Path(folder)
    current, previous = folder / CHECKPOINT, folder / PREVIOUS_CHECKPOINT
    damage = {}
    for path in (current, previous):
        if not path.exists():
            continue
        try:
            state = _load(path)
        except Exception as error:  # torch reports damage with many exception types
            damage[path] = f"{type(error).__name__}: {error}"
            continue
        if path == previous:
            if current in damage:
                os.replace(current, folder / (CHECKPOINT + ".corrupt"))
            log.warning("%s: resuming from %s at %d frames (one batch back)",
                        f"{current} is unreadable ({damage[current]}; kept as "
                        f"{CHECKPOINT}.corrupt)" if current in damage else f"{current} is missing",
                        previous, int(state["frames"]))
        return state
    if not damage:
        return None
    details = "\n  ".join(f"{path}: {why}" for path, why in damage.items())
    raise RunError(
        f"No readable checkpoint in {folder}:\n  {details}\nRestore one of them from a backup, "
        f"or start the run over with overwrite=true (it deletes the run's files).")


def checkpoint_run(state: dict, folder: str | os.PathLike) -> tuple[dict | None, str]:
    """(identity, run id) stored in a training checkpoint; a checkpoint written before
    identities were recorded gives (None, the id its wandb run was given then)."""
    if "run" in state:
        run = json.loads(state["run"])
        return run["identity"], run["id"]
    return None, hashlib.sha1(str(Path(folder).resolve()).encode()).hexdigest()[:12]
