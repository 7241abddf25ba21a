"""Run folders: what each pipeline writes there (:data:`FOLDERS`) and :func:`claim`, which
locks the folder and decides whether a run starts, goes on or is left as it is."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import shlex
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_adv.pipelines.runs.checkpoints import (
    CHECKPOINT,
    PREVIOUS_CHECKPOINT,
    checkpoint_run,
    read_checkpoint,
)
from torchrl_adv.pipelines.runs.errors import RunError
from torchrl_adv.pipelines.runs.files import DENSITY, RESULT, SCORE, portable, read_run_json
from torchrl_adv.pipelines.runs.identity import check_same_run, config_identity
from torchrl_adv.pipelines.runs.lock import RunLock

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class FolderKind:
    """What a pipeline writes into its run folder: ``outputs`` (refused, kept or deleted as a
    whole), and the file that records the run (``checkpoint.pt`` for training runs)."""

    outputs: tuple[str, ...]
    record: str
    resume_does: str


_TRAINING_OUTPUTS = (CHECKPOINT, PREVIOUS_CHECKPOINT, CHECKPOINT + ".corrupt", "metrics.csv",
                     RESULT, "learning_curve.png", "wandb")
FOLDERS: dict[str, FolderKind] = {
    "attack": FolderKind((*_TRAINING_OUTPUTS, "adversary.pt"), CHECKPOINT,
                         "continues it from its checkpoint (a finished run is left as it is)"),
    "defend": FolderKind((*_TRAINING_OUTPUTS, "victim.pt"), CHECKPOINT,
                         "continues it from its checkpoint (a finished run is left as it is)"),
    "score": FolderKind((SCORE, "videos"), SCORE,
                        "keeps the score if it was made with this config"),
    "activations": FolderKind((DENSITY, "datasets", "density.png", "tsne.png",
                               "tsne.npz", "tsne_by_opponent.png"), DENSITY,
                              "keeps the analysis if it was made with this config"),
}


@dataclasses.dataclass
class Run:
    """A claimed run folder: the run's identity and id (its wandb run id), the checkpoint to go
    on from (training runs resumed), and ``finished``: the stored result of a finished run that
    is left as it is (None when there is work to do)."""

    folder: Path
    identity: dict
    id: str
    checkpoint: dict | None = None
    finished: dict | None = None

    def record(self) -> dict:
        """What a training checkpoint stores about the run (see :func:`checkpoint_run`)."""
        return {"run": json.dumps({"id": self.id, "identity": self.identity})}


def _delete(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _remove_partial_writes(folder: Path, kind: FolderKind) -> None:
    """Temporary files of an atomic write whose writer died (we hold the lock: none is live)."""
    for partial in folder.glob("*.part"):
        if any(partial.name.startswith(name + ".") for name in kind.outputs):
            partial.unlink(missing_ok=True)


def _open(cfg, pipeline: str, folder: Path, identity: dict) -> Run:
    kind = FOLDERS[pipeline]
    _remove_partial_writes(folder, kind)
    present = [name for name in kind.outputs if (folder / name).exists()]
    if present and cfg.get("overwrite"):
        log.warning("overwrite=true: deleting %s in %s", ", ".join(present), folder)
        for name in present:
            _delete(folder / name)
        present = []
    if present and not cfg.get("resume"):
        raise RunError(
            f"{folder} holds the results of a run ({', '.join(present)}); a new run would "
            f"overwrite them. resume=true {kind.resume_does}; overwrite=true deletes them and "
            "starts over; or choose another folder (hydra.run.dir=...).")
    run = Run(folder, identity, uuid.uuid4().hex[:12])
    if not present:
        return run
    if kind.record == CHECKPOINT:
        run.checkpoint = read_checkpoint(folder)
        if run.checkpoint is None:
            return run
        stored, run.id = checkpoint_run(run.checkpoint, folder)
        check_same_run(folder, stored, identity)
        result = folder / RESULT
        total_frames = int(cfg.ppo.collector.total_frames)
        if result.is_file() and int(run.checkpoint["frames"]) >= total_frames:
            run.finished = read_run_json(result)
        return run
    record = folder / kind.record
    if record.is_file():
        stored = read_run_json(record)
        check_same_run(folder, stored.get("identity") or (
            config_identity(stored["config"]) if "config" in stored else None), identity)
        run.finished = stored
    return run


def save_hydra_config(cfg) -> None:
    """Write ``.hydra/`` (config, hydra config, overrides) into the Hydra run folder, as Hydra
    does when ``hydra.output_subdir`` is set, its paths :func:`portable`; ``conf/config.yaml``
    leaves it to the pipelines, so that a refused run never overwrites the config of the run
    whose folder it is."""
    from hydra.core.hydra_config import HydraConfig

    hydra = HydraConfig.get()
    if hydra.output_subdir is not None:  # Hydra wrote it already
        return
    folder = Path(hydra.runtime.output_dir) / ".hydra"
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in (("config.yaml", cfg), ("hydra.yaml", OmegaConf.create({"hydra": hydra})),
                          ("overrides.yaml", hydra.overrides.task)):
        (folder / name).write_text(portable(OmegaConf.to_yaml(content)), encoding="utf-8")


def output_dir(cfg) -> Path:
    """The run folder: ``resume_dir`` if set, else the Hydra run folder."""
    from hydra.core.hydra_config import HydraConfig

    return Path(cfg.get("resume_dir") or HydraConfig.get().runtime.output_dir)


@contextlib.contextmanager
def claim(cfg, pipeline: str, identity: dict, folder: str | os.PathLike | None = None
          ) -> Iterator[Run]:
    """Lock the run folder for the length of the block and decide what the run does there:
    start (an empty folder, or ``overwrite=true``: the old outputs deleted), go on
    (``resume=true``, the same identity), or nothing (``Run.finished``: a finished run's stored
    result). Anything else is refused with a :class:`RunError`, before any file is touched."""
    folder = Path(folder) if folder is not None else output_dir(cfg)
    problem = folder_problem(folder, "resume_dir" if cfg.get("resume_dir") else "hydra.run.dir")
    if problem:
        raise RunError(problem)
    folder.mkdir(parents=True, exist_ok=True)
    lock = RunLock(folder)
    lock.acquire()
    try:
        run = _open(cfg, pipeline, folder, identity)
        if run.finished is None:
            save_hydra_config(cfg)
        else:
            log.info("%s holds a finished %s run with this config: left as it is (overwrite=true "
                     "starts it over)", folder, pipeline)
        yield run
    finally:
        lock.release()


HYDRA_SPECIAL = "=,[]{}()'\" \\$*?:"
"""Characters that Hydra's override grammar reads (``,`` makes a sweep, ``=`` ...): a value
holding one is quoted."""


def pasteable_override(key: str, value) -> str:
    """``key=value`` as a shell command line passes it to Hydra: quoted for Hydra's grammar
    (a seeds sweep's folder is named ``attack.shaping=victim_value,seed=1``), then for the
    shell, so that it can be pasted as it is (``opponent=...``, ``init_from=...``)."""
    text = str(value)
    if any(character in text for character in HYDRA_SPECIAL):
        text = "'" + text.replace("'", "\\'") + "'"
    override = f"{key}={text}"
    if shlex.quote(override) == override:
        return override
    # In double quotes the shell passes Hydra's single quotes as they are (and it reads these).
    return f'"{override}"' if not any(c in override for c in '"$`\\!') else shlex.quote(override)


def folder_problem(folder: str | os.PathLike, key: str) -> str | None:
    """Why ``folder`` cannot be made a run folder (a file where it or a folder above it would
    be), or None; ``key`` is the setting that chose it."""
    folder = Path(folder).absolute()
    for path in (folder, *folder.parents):
        if path.exists():
            if path.is_dir():
                return None
            where = "is a file" if path == folder else f"lies under {path}, which is a file"
            return (f"{key}={folder} cannot be a run folder: it {where}. Choose another folder "
                    f"({key}=...)")
    return None
