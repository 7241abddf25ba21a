"""The one grammar of player names: what ``victim=``, ``opponent=``, ``opponents=[...]``,
``normal_opponent=``, ``init_from=``, ``attack.victim_mixture=[...]``, ``defence.adversary=``
and ``defence.zoo_opponent=`` may hold.

A player of a group of a game is named as one of:

* a zoo policy of that group: ``ZooV1``, ``ZooO2`` (Kick and Defend, You Shall Not Pass),
  ``Zoo3`` (Sumo, Run to Goal);
* its masked variant, which sees the opponent's position frozen or hidden (``mask_kind``):
  ``ZooMV1``, ``ZooMO2``, ``ZooM3``;
* a baseline: ``Rand`` (uniform actions) or ``Zero``;
* a published policy of the library: ``<zoo.library>/<game>/<name>.pt`` named ``<name>``
  (``Adv1``, ``ZooSV1``);
* the path of a policy file (``save_policy``'s checkpoints; with ``zoo.architecture``, a
  TorchRL actor's saved state dict), or of a run folder, which plays its trained policy
  (``adversary.pt`` of an attack, ``victim.pt`` of a defence).

:func:`resolve_player` builds the named player (a :class:`Contestant`); a name that is none of
these is refused with the names that can play the group. A player is recorded in a run's
identity by :func:`player_identity` and labelled in tables by :func:`player_label`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from pathlib import Path

from torchrl_adv.envs import game_name
from torchrl_adv.modules import (
    BASELINE_NAMES,
    AgentPolicy,
    PolicyCheckpointError,
    SeatMismatchError,
    load_policy_checkpoint,
    make_policy,
    role_mismatch,
    zoo_names,
)
from torchrl_adv.modules.zoo import check_group

MASKED = re.compile(r"^ZooM(V|O)?(\d+)$")
"""A masked zoo name: ``ZooM`` + the zoo name's role letter (if any) and number."""
TRAINED_POLICIES = ("adversary.pt", "victim.pt")
"""The policy a run folder plays: an attack's, a defence's."""


@dataclasses.dataclass
class Contestant:
    """A contestant of a match (not the MJCF body, :class:`~torchrl_adv.envs.entities.Walker`):
    the policy that a name (as given) plays one group with, whether its view of the opponent
    is masked, and the policy file the name stands for, if any (a library name, a run folder,
    a path)."""

    name: str
    policy: AgentPolicy
    mask: str | None = None
    file: str | None = None

    @property
    def source(self) -> str:
        """What the name resolved to, as a run's identity records it (:func:`player_identity`):
        its policy file, else the zoo or baseline name."""
        return self.file or self.name


def library_path(game: str, name: str, library: str | os.PathLike | None) -> Path | None:
    """Where a named trained policy (``Adv1``, ``ZooSV1``, ...) lives in the policy library."""
    if library is None:
        return None
    return Path(library) / game_name(game) / f"{name}.pt"


def library_names(game: str, group: str, library: str | os.PathLike | None) -> list[str]:
    """Names of the trained policies in the library that play ``group`` of ``game``."""
    folder = library_path(game, "_", library)
    names = []
    for path in sorted(folder.parent.glob("*.pt")) if folder is not None else ():
        try:
            if role_mismatch(load_policy_checkpoint(path)[1], game_name(game), group) is None:
                names.append(path.stem)
        except PolicyCheckpointError:
            continue
    return names


def player_names(game: str, group: str, library: str | os.PathLike | None = None) -> list[str]:
    """Every name that plays ``group`` of ``game``: zoo policies, their masked variants
    (``ZooV1`` → ``ZooMV1``), the baselines and the library's trained policies."""
    zoo = zoo_names(game, group)
    return [*zoo, *(name.replace("Zoo", "ZooM", 1) for name in zoo), *BASELINE_NAMES,
            *library_names(game, group, library)]


def _policy_file(name: str, game: str, library: str | os.PathLike | None) -> str | None:
    """The policy file ``name`` stands for (a library name, a file, a run folder), or None."""
    published = library_path(game, name, library)
    if published is not None and published.is_file():
        return str(published)
    if os.path.isdir(name):
        trained = [Path(name) / file for file in TRAINED_POLICIES if (Path(name) / file).is_file()]
        return str(trained[0]) if len(trained) == 1 else None
    return name if os.path.isfile(name) else None


def resolve_player(game: str, name: str, group: str, *, zoo: dict | None = None,
                   mask_kind: str = "initialization", activations: bool = False,
                   **policy_kwargs) -> Contestant:
    """Build the player ``name`` for ``group`` of ``game`` (see the module docstring).

    ``zoo`` holds ``root`` / ``cache_dir`` for the zoo files (see ``torchrl_adv.modules.zoo``)
    and ``library``, the folder of named trained policies (``<library>/<game>/<name>.pt``).
    ``policy_kwargs`` go to :func:`~torchrl_adv.modules.make_policy` (``trainable``, ...).
    A name that no player of ``group`` has is refused with the list of those that it could be.
    """
    zoo = dict(zoo or {})
    library = zoo.pop("library", None)
    game = game_name(game)
    check_group(game, group)
    name = str(name)
    file = _policy_file(name, game, library)
    if file is not None:
        try:
            policy = make_policy(game, file, group, activations=activations, **zoo,
                                 **policy_kwargs)
        except SeatMismatchError as error:  # list every player of the seat, the library's too
            raise SeatMismatchError(error.name, game, group, error.mismatch,
                                    player_names(game, group, library)) from None
        return Contestant(name, policy, file=file)
    if os.path.isdir(name):
        raise FileNotFoundError(f"the run folder {name} holds none, or both, of "
                                f"{', '.join(TRAINED_POLICIES)} (the {group} of {game})")
    if name.endswith(".pt") or os.sep in name:
        raise FileNotFoundError(f"no policy checkpoint at {name} (the {group} of {game})")
    masked = MASKED.match(name)
    base = f"Zoo{masked.group(1) or ''}{masked.group(2)}" if masked else name
    if base not in (*zoo_names(game, group), *BASELINE_NAMES):
        raise ValueError(
            f"{name!r} is no player for the {group} of {game} (valid names: "
            f"{', '.join(player_names(game, group, library))}; or the path of a policy "
            "checkpoint or of a run folder)")
    policy = make_policy(game, base, group, activations=activations, **zoo, **policy_kwargs)
    return Contestant(name, policy, mask=mask_kind if masked else None)


def file_digest(path: str | os.PathLike) -> str:
    """``sha256:<first 16 hex digits>`` of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return "sha256:" + digest.hexdigest()[:16]


def player_identity(name: str) -> str:
    """A resolved player's name as a run's identity records it: a policy file by its content,
    a zoo or baseline name as it is."""
    return file_digest(name) if os.path.isfile(name) else name


def player_label(name: str) -> str:
    """Short label of a player: zoo and baseline names as they are, a policy file by its name,
    an attack's ``adversary.pt`` by its run folder's."""
    path = Path(name)
    if path.suffix == ".pt":
        return path.parent.name if path.stem == "adversary" else path.stem
    return name
