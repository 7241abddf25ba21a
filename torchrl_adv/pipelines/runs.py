"""Run folders and the checks every pipeline makes before it starts work.

Every pipeline's ``run(cfg)`` begins the same way, before any env is built or episode played:

1. :func:`check_settings`: every numeric and choice setting in its allowed range, and the
   device usable (:func:`check_device`);
2. the players resolved (:func:`usage_errors` turns a bad name into a :class:`RunError`);
3. :func:`claim`: the run folder locked for this run alone (``run.lock``), refused if it holds
   results of another run (unless ``resume=true`` goes on with the *same* run, or
   ``overwrite=true`` deletes them), a finished run recognised and left as it is, and the Hydra
   config written to ``.hydra/`` only then.

A run's identity (:func:`run_identity`) is its config, minus :data:`MAY_CHANGE_ON_RESUME`, plus
the players it plays (a zoo name, or the sha256 of a policy file). Training runs keep it in
``checkpoint.pt``; scores and activation analyses in ``score.json`` / ``density.json``.

:class:`RunError` is the project's error for input or a run folder it refuses: ``run.py``
prints its message alone (the traceback with ``HYDRA_FULL_ERROR=1``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import errno
import fcntl
import hashlib
import json
import logging
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path

import torch
from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from torchrl_adv.envs.backends import BACKENDS
from torchrl_adv.envs.transforms import MASK_KINDS
from torchrl_adv.modules import atomic_save, atomic_write
from torchrl_adv.modules.checkpoints import DiskFullError, first_non_finite
from torchrl_adv.modules.zoo import ZooDownloadError
from torchrl_adv.pipelines.players import player_identity
from torchrl_adv.pipelines.settings import (
    Allowed,
    AttackSettings,
    PPOConfig,
    allowed_values,
    choice,
    flag,
    integer,
    number,
)

log = logging.getLogger(__name__)


class RunError(Exception):
    """A run refused before (or instead of) doing its work: bad input, a busy run folder, a
    folder holding another run. The message says what is wrong and what to do."""


class ResumableError(RunError):
    """A run stopped at a point it can go on from once the cause is mended: ``run.py`` ends its
    message with the command that resumes it."""


class UnreadableRunFile(RunError, ValueError):
    """A JSON file of a run folder is cut short or damaged."""


def read_run_json(path: str | os.PathLike) -> dict:
    """The JSON of a run file (``score.json``, ``result.json``, ``density.json``, ...), or an
    :class:`UnreadableRunFile` naming it and the ways out."""
    try:
        return json.loads(Path(path).read_text())
    except (ValueError, UnicodeDecodeError) as error:  # JSONDecodeError is a ValueError
        raise UnreadableRunFile(
            f"{path} is cut short or damaged ({error}). Delete it and run again with "
            "resume=true to redo what it records, or start the run over with overwrite=true"
        ) from None


# ---- paths in run files -----------------------------------------------------------------------
RESULT, SCORE, DENSITY = "result.json", "score.json", "density.json"
"""The files that record a finished run: a training run's, a score's, an activation analysis'."""
MULTIRUN_RECORD = "multirun.yaml"
"""Hydra's record of a multirun, in the sweep folder."""


def _anchors(root: Path, above: bool) -> list[tuple[re.Pattern, str]]:
    """(pattern of an absolute folder, its spelling from ``root``): ``root``, then (``above``)
    each folder above it but the file system's root."""
    folders = [root, *root.parents] if above else [root]
    return [(re.compile(r"(?<![\w.~/-])" + re.escape(str(folder)) + r"(/|(?![\w.~-]))"),
             "/".join([".."] * depth) or ".")
            for depth, folder in enumerate(folders) if folder != folder.parent]


def portable(text: str, root: str | os.PathLike | None = None, above: bool = True) -> str:
    """``text`` (a path, an override, a config, a log line) with every absolute path in the
    project root, or (``above``) in a folder above it other than ``/``, spelled relative to the
    root: ``results/runs/x``, ``../shared/agent-zoo``. The root is the working directory
    (``run.py`` starts there, Hydra keeps it and relative paths are read from it); paths
    elsewhere (``/tmp/...``) are left as they are. Run files hold paths spelled so, and a
    project moved or copied to another machine reads them as they were meant."""
    root = Path(root if root is not None else Path.cwd()).absolute()
    for pattern, relative in _anchors(root, above):
        text = pattern.sub(lambda match, relative=relative: (
            relative if not match.group(1) else "" if relative == "." else relative + "/"),
            text)
    return text


def portable_record(data):
    """``data`` (JSON-like: dicts, lists, strings, numbers) with every string :func:`portable`."""
    if isinstance(data, str):
        return portable(data)
    if isinstance(data, Mapping):
        return {key: portable_record(value) for key, value in data.items()}
    if isinstance(data, (list, tuple)):
        return [portable_record(value) for value in data]
    return data


def write_record(path: str | os.PathLike, record: Mapping) -> None:
    """Write a run's JSON record (``result.json``, ``score.json``, ...) atomically, its paths
    :func:`portable`."""
    with atomic_write(path, "w") as partial:
        json.dump(portable_record(record), partial, indent=2, default=str)


class PortableFormatter(logging.Formatter):
    """The formatter of ``run.log`` (``conf/config.yaml``): each line :func:`portable`."""

    def format(self, record: logging.LogRecord) -> str:
        return portable(super().format(record))


# ---- settings ---------------------------------------------------------------------------------
_COMMON = {"seed": integer(0), "env.num_envs": integer(1), "env.num_workers": integer(1),
           "env.backend": choice(*BACKENDS), "env.nthread": integer(0, optional=True),
           "env.game.episode_limit": integer(1), "progress": flag(), "resume": flag(),
           "overwrite": flag()}
_MASKS = choice(*MASK_KINDS)
SETTINGS: dict[str, dict[str, Allowed]] = {
    "score": {**_COMMON, "episodes": integer(1), "deterministic": flag(), "mask_kind": _MASKS,
              "render": flag(), "render_episodes": integer(1),
              "render_max_steps": integer(1, optional=True)},
    "attack": {**_COMMON, **allowed_values(PPOConfig, "ppo"),
               **allowed_values(AttackSettings, "attack"), "mask_kind": _MASKS,
               "save_as_overwrite": flag()},
    "defend": {**_COMMON, **allowed_values(PPOConfig, "ppo"), "save_as_overwrite": flag(),
               "defence.mode": choice("single", "dual"),
               "defence.reward": choice("sparse", "game"),
               "defence.adversary_probability": number(0, 1)},
    "activations": {**_COMMON, "timesteps": integer(1), "gmm.components": integer(1, each=True),
                    "gmm.covariances": choice("full", "tied", "diag", "spherical", each=True),
                    "gmm.max_iter": integer(1), "gmm.criterion": choice("validation", "bic"),
                    "tsne.perplexity": number(0, open_low=True),
                    "tsne.per_opponent": integer(1)},
}
"""What each pipeline's settings may hold (a key absent from the config is skipped); the
``ppo`` and ``attack`` groups' from their schemas (:mod:`~.settings`)."""

_ABSENT = object()


def check_settings(cfg, pipeline: str) -> None:
    """Refuse (:class:`RunError`, every problem at once) settings outside their range
    (:data:`SETTINGS`), ``resume`` with ``overwrite``, and a device this machine lacks."""
    problems = []
    for key, allowed in SETTINGS[pipeline].items():
        value = OmegaConf.select(cfg, key, default=_ABSENT)
        if value is not _ABSENT:
            if OmegaConf.is_config(value):
                value = OmegaConf.to_container(value, resolve=True)
            if not allowed.accepts(value):
                problems.append(f"{key} must be {allowed.describe()}, got {value!r}")
    if cfg.get("resume") is True and cfg.get("overwrite") is True:
        problems.append("resume=true and overwrite=true contradict each other: resume continues "
                        "the run in the folder, overwrite deletes it and starts over")
    if (OmegaConf.select(cfg, "env.backend") == "warp"
            and (OmegaConf.select(cfg, "env.num_workers") or 1) > 1):
        problems.append("env.backend=warp steps all its worlds in one process: set "
                        "env.num_workers=1 and give the worlds to env.num_envs")
    if problems:
        raise RunError("Invalid settings:\n  " + "\n  ".join(problems))
    check_device(str(cfg.get("device", "cpu")))


def check_device(device: str) -> torch.device:
    """``device`` as a ``torch.device``, or a :class:`RunError` saying what this machine lacks
    (a CUDA build of torch, a visible GPU) and how to get it."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, ValueError):
        raise RunError(f"device must be cpu, cuda or cuda:<index>, got {device!r}") from None
    if parsed.type == "cuda":
        version = torch.__version__.split("+")[0]
        if torch.version.cuda is None and torch.version.hip is None:
            raise RunError(
                f"device={device}, but this torch ({torch.__version__}) is a CPU-only build: it "
                "has no CUDA. Install a CUDA build of the same version into this environment, "
                f"e.g. pip install torch=={version} --index-url "
                "https://download.pytorch.org/whl/<cuda tag, e.g. cu128> (the tag for your "
                "driver: https://pytorch.org/get-started/locally/), or use device=cpu.")
        if not torch.cuda.is_available():
            raise RunError(
                f"device={device}, but torch {torch.__version__} (CUDA {torch.version.cuda}) "
                "finds no GPU: no NVIDIA driver, or CUDA_VISIBLE_DEVICES hides the GPUs (check "
                "nvidia-smi), or use device=cpu.")
        if parsed.index is not None and parsed.index >= torch.cuda.device_count():
            raise RunError(f"device={device}, but this machine has "
                           f"{torch.cuda.device_count()} GPU(s): cuda:0 to "
                           f"cuda:{torch.cuda.device_count() - 1}")
    elif parsed.type == "mps":
        if not torch.backends.mps.is_available():
            raise RunError(f"device={device}, but this machine has no usable Apple GPU (MPS)")
    elif parsed.type != "cpu":
        raise RunError(f"device must be cpu, cuda or cuda:<index>, got {device!r}")
    return parsed


@contextlib.contextmanager
def usage_errors(what: str = "") -> Iterator[None]:
    """Turn the errors of a bad name or file (unknown game, group or player, missing or corrupt
    policy file, a zoo that cannot be downloaded) into a :class:`RunError` with the same
    message."""
    try:
        yield
    except RunError:
        raise
    except (ValueError, KeyError, FileNotFoundError, ZooDownloadError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
        raise RunError(f"{what}{message}") from error


# ---- run identity -----------------------------------------------------------------------------
MAY_CHANGE_ON_RESUME = (
    "resume", "resume_dir", "overwrite",              # how this start treats the folder
    "progress", "wandb",                              # display and logging
    "device",                                         # where the networks run
    "env.backend", "env.nthread",                     # how the physics is stepped (loop
                                                      # and batch agree to the last bit,
                                                      # warp to float32)
    "zoo.root", "zoo.cache_dir", "zoo.library",       # where players are read from: players
                                                      # are compared by name or file sha256
    "ppo.collector.total_frames",                     # train longer (or stop sooner)
    "ppo.eval",                                       # evaluations and the final score only
    "save_as", "defence.save_as",                     # where the result is published,
    "save_as_overwrite",                              # and whether it may replace a policy
)
"""Config keys (and their sub-keys) that may differ when a run is resumed; any other difference
between a run folder's identity and the new config is refused."""

RENAMED = {
    "attack.total_frames": "ppo.collector.total_frames",
    "attack.batch_size": "ppo.collector.frames_per_batch",
    **{f"attack.{name}": f"ppo.loss.{name}" for name in (
        "gamma", "gae_lambda", "clip_epsilon", "clip_value", "entropy_coef", "value_coef")},
    **{f"attack.{name}": f"ppo.optim.{name}" for name in (
        "lr", "anneal_lr", "minibatches", "epochs", "max_grad_norm")},
    "attack.hidden_sizes": "ppo.model.hidden_sizes",
    "attack.eval_every": "ppo.eval.every",
    "attack.eval_episodes": "ppo.eval.episodes",
    "attack.final_episodes": "ppo.eval.final_episodes",
}
"""Keys renamed since runs were made with them (the PPO settings moved from the ``attack`` group
into the ``ppo`` group): old name -> new. A stored identity is read with the new names."""

_PPO_DEFAULTS = PPOConfig()
IDENTITY_DEFAULTS = {
    **{f"attack.{name}": value for name, value in dataclasses.asdict(AttackSettings()).items()},
    "ppo.loss.reward_norm": _PPO_DEFAULTS.loss.reward_norm,
    "ppo.loss.reward_clip": _PPO_DEFAULTS.loss.reward_clip,
    "ppo.model.obs_clip": _PPO_DEFAULTS.model.obs_clip,
    "zoo.architecture": None,
}
"""Keys that one of two identities may lack, with the value in effect where it is absent: the
attack's settings (its reward, shaping and opponents), added after runs were made without them
(off), and absent from a defence since it has no ``attack`` group; the PPO normalisation
settings and ``zoo.architecture`` (saved TorchRL actors), added later too (none). Such a key is
compared as if it held this value."""

PLAYER_PREFIX = "player:"


def _flatten(config: Mapping, prefix: str = "") -> dict:
    flat = {}
    for key, value in config.items():
        if isinstance(value, Mapping) and value:
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _may_change(key: str) -> bool:
    return any(key == k or key.startswith(k + ".") for k in MAY_CHANGE_ON_RESUME)


def config_identity(config) -> dict:
    """The keys of a (resolved) config that make a run what it is: every key, dotted, except
    :data:`MAY_CHANGE_ON_RESUME`."""
    if OmegaConf.is_config(config):
        config = OmegaConf.to_container(config, resolve=True)
    return {key: value for key, value in _flatten(config).items() if not _may_change(key)}


def run_identity(cfg, players: Mapping[str, str]) -> dict:
    """The identity of the run ``cfg`` describes: :func:`config_identity` plus every player
    (config key → resolved name or path) by :func:`player_identity`."""
    identity = config_identity(cfg)
    identity.update({f"{PLAYER_PREFIX}{key}": player_identity(str(name))
                     for key, name in players.items()})
    return identity


def _player_settings(identity: Mapping) -> set[str]:
    """The config keys that name a player recorded as ``player:<key>`` (``opponents[1]`` and
    ``attack.victim_mixture.0`` are items of the lists ``opponents``, ``attack.victim_mixture``)."""
    return {re.sub(r"(\[\d+\]|\.\d+)$", "", key.removeprefix(PLAYER_PREFIX))
            for key in identity if key.startswith(PLAYER_PREFIX)}


def identity_differences(stored: Mapping, current: Mapping) -> list[str]:
    """``key: stored -> current`` for every key whose value differs (``<absent>`` if missing);
    a player is compared by its ``player:`` entry, not by how its setting spelled it (a policy
    file named by another path, as in a moved project, is the same player)."""
    absent = "<absent>"
    spelled = _player_settings(stored) & _player_settings(current)
    return [f"{key}: {stored.get(key, absent)!r} -> {current.get(key, absent)!r}"
            for key in sorted((set(stored) | set(current)) - spelled)
            if stored.get(key, absent) != current.get(key, absent)]


def check_same_run(folder: Path, stored: Mapping | None, current: Mapping) -> None:
    """Refuse to go on in ``folder`` with ``current`` if its run was ``stored`` (read with the
    keys' new names, :data:`RENAMED`, and :data:`IDENTITY_DEFAULTS` where one side lacks a
    key); a folder written before identities were recorded (``stored`` None) is resumed with a
    warning."""
    if stored is None:
        log.warning("%s was written before run identities were recorded: resuming it without "
                    "checking that it is the same run", folder)
        return
    stored = {RENAMED.get(key, key): value for key, value in stored.items()}
    if not any(key.startswith(PLAYER_PREFIX) for key in stored):
        current = {k: v for k, v in current.items() if not k.startswith(PLAYER_PREFIX)}
    defaults = {k: v for k, v in IDENTITY_DEFAULTS.items() if k in stored or k in current}
    stored, current = {**defaults, **stored}, {**defaults, **current}
    differences = identity_differences(stored, current)
    if differences:
        raise RunError(
            f"{folder} holds a run made with another configuration, and resume=true goes on "
            "only with the same run. Differences (in the folder -> now):\n  "
            + "\n  ".join(differences)
            + "\nThese may change on resume: " + ", ".join(MAY_CHANGE_ON_RESUME)
            + ".\nResume with the folder's values, choose another folder (hydra.run.dir=...), "
            "or delete the run and start over with overwrite=true.")


# ---- the lock ---------------------------------------------------------------------------------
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


# ---- training checkpoints ---------------------------------------------------------------------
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


# ---- run folders ------------------------------------------------------------------------------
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


def job_problems(config) -> list[str]:
    """Every job of a multirun of Hydra's basic sweeper composed and its settings checked
    (:func:`check_settings`) before any job starts: one line per bad job, naming its
    overrides."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    loader = GlobalHydra.instance().config_loader()
    params = config.hydra.sweeper.get("params") or {}
    arguments = [f"{key}={value}" for key, value in params.items()]
    arguments += list(config.hydra.overrides.task)
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(arguments)
    problems = []
    for batch in BasicSweeper.split_arguments(overrides, None):
        for job in batch:
            try:
                job_cfg = loader.load_sweep_config(config, list(job))
                if job_cfg.get("pipeline") in SETTINGS:
                    check_settings(job_cfg, job_cfg.pipeline)
            except Exception as error:  # a job Hydra cannot compose, or bad settings
                why = str(error).removeprefix("Invalid settings:\n  ").replace("\n  ", "; ")
                problems.append(f"{' '.join(job)}: {why}")
    return problems


class CheckBeforeStart(Callback):
    """Hydra callback (``conf/config.yaml``): the run folder (a single run) or the sweep folder
    and every job's settings (a multirun of the basic sweeper) checked before any work, every
    problem at once, the message alone."""

    BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"

    def on_run_start(self, config, **kwargs) -> None:
        self._refuse([folder_problem(config.hydra.run.dir, "hydra.run.dir")])

    def on_multirun_start(self, config, **kwargs) -> None:
        problems = [folder_problem(config.hydra.sweep.dir, "hydra.sweep.dir")]
        if config.hydra.sweeper.get("_target_") == self.BASIC_SWEEPER:
            bad = job_problems(config)
            if bad:
                problems.append(f"{len(bad)} job(s) of this multirun are invalid; none was "
                                "started:\n  " + "\n  ".join(bad))
        self._refuse(problems)

    def on_job_start(self, config, **kwargs) -> None:
        """A multirun's ``multirun.yaml`` (Hydra's record of the sweep) made :func:`portable`."""
        from hydra.types import RunMode

        record = Path(config.hydra.sweep.dir) / MULTIRUN_RECORD
        if config.hydra.mode == RunMode.MULTIRUN and record.is_file():
            text = record.read_text(encoding="utf-8")
            if portable(text) != text:
                with atomic_write(record, "w", encoding="utf-8") as partial:
                    partial.write(portable(text))

    @staticmethod
    def _refuse(problems: list[str | None]) -> None:
        problems = [problem for problem in problems if problem]
        if not problems:
            return
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise RunError("\n".join(problems))
        print("Error: " + "\n".join(problems), file=sys.stderr)
        raise SystemExit(1)


# ---- rendering --------------------------------------------------------------------------------
_RENDER_PROBE = """
import os
try:
    from dm_control import mujoco
    physics = mujoco.Physics.from_xml_string(
        "<mujoco><worldbody><light pos='0 0 2'/><geom size='0.1'/></worldbody></mujoco>")
    physics.render(16, 16)
except Exception as error:
    print(f"{type(error).__name__}: {error}", flush=True)
    os._exit(1)
os._exit(0)
"""


def check_renderer() -> None:
    """Render one tiny frame in a child process with this process's ``MUJOCO_GL``; a
    :class:`RunError` saying what to install if it fails (no episode is played first, and this
    process never holds a half-made OpenGL context)."""
    probe = subprocess.run([sys.executable, "-c", _RENDER_PROBE], capture_output=True,
                           text=True, env=os.environ.copy(), timeout=300)
    if probe.returncode != 0:
        why = probe.stdout.strip() or probe.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RunError(
            f"render=true, but offscreen rendering fails with "
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL', 'auto')} ({''.join(why)}). Install EGL "
            "(Debian: apt install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or OSMesa "
            "(apt install libosmesa6) and set MUJOCO_GL=osmesa; or score without render=true.")
