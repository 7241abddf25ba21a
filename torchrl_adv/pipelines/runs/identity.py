"""A run's identity (:func:`run_identity`): its config, minus
:data:`MAY_CHANGE_ON_RESUME`, plus the players it plays (a zoo name, or the sha256 of a policy
file); :func:`check_same_run` lets a resumed run go on only with the same identity."""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Mapping
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_adv.pipelines.playing.players import player_identity
from torchrl_adv.pipelines.runs.errors import RunError
from torchrl_adv.pipelines.settings import AttackRunSettings, AttackSettings, PPOConfig

log = logging.getLogger(__name__)


MAY_CHANGE_ON_RESUME = (
    "resume", "resume_dir", "overwrite",              # how this start treats the folder
    "progress", "wandb",                              # display and logging
    "device",                                         # where the networks run
    "env.backend", "env.nthread", "env.warp_device",  # how the physics is stepped (loop
                                                      # and batch agree to the last bit,
                                                      # warp to float32)
    "zoo.root", "zoo.cache_dir", "zoo.library",       # where players are read from: players
                                                      # are compared by name or file sha256
    "ppo.collector.total_frames",                     # train longer (or stop sooner)
    "ppo.optim.anneal_frames",                        # the lr's decay: checked against the
                                                      # checkpoint's instead (train_ppo)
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
    "ppo.model.init_std": _PPO_DEFAULTS.model.init_std,
    "ppo.model.obs_norm_update": _PPO_DEFAULTS.model.obs_norm_update,
    "zoo.architecture": None,
    "mask_kind": AttackRunSettings().mask_kind,
}
"""Keys that one of two identities may lack, with the value in effect where it is absent: the
attack's settings (its reward, shaping and opponents), added after runs were made without them
(off), and absent from a defence since it has no ``attack`` group; the PPO normalisation
settings, the fresh adversary's ``init_std``, the observation normaliser's update schedule and
``zoo.architecture`` (saved TorchRL actors), added later too (none), and the attack's
``mask_kind`` (an attack's config holds it since the schema is its only home). Such a key is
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
    """The config keys that name a player recorded as ``player:<key>`` (``opponents[1]``,
    ``attack.victim_mixture.0``: items of the lists ``opponents``, ``attack.victim_mixture``)."""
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
