"""Play episodes between any two players of a game and count who won: the one env builder of
the pipelines (:func:`make_match_env`; its options from the config:
:func:`~torchrl_adv.pipelines.settings.env_options`), TorchRL's
collectors playing the players' actors, and the publication of trained policies. Players are
named and built by :mod:`~.players`."""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import Compose, InitTracker, StepCounter, TransformedEnv
from torchrl.envs.utils import ExplorationType
from tqdm.auto import tqdm

from torchrl_adv.envs import (
    GAMES,
    LEARNER_REWARDS,
    EpisodeCoin,
    GoalReward,
    OutcomeReward,
    game_name,
    make_env,
    mask_opponent,
)
from torchrl_adv.modules import AgentPolicy, atomic_write
from torchrl_adv.pipelines.playing.players import Contestant, file_digest, library_path
from torchrl_adv.pipelines.runs.interrupts import start_workers

CHOICE_KEY = ("opponent", "use_adversary")
"""Where an opponent mixture's per-episode coin is kept: True plays the adversary."""


def make_match_env(game: str, players: Mapping[str, Contestant | Sequence[Contestant]], *,
                   num_envs: int = 16, seed: int = 0, reward_group: str | None = None,
                   reward: str = "outcome", episode_coin: float | Mapping | None = None,
                   **env_kwargs) -> TransformedEnv:
    """The one env builder of the pipelines: ``num_envs`` batched games of ``game`` with what
    ``players`` (group → the player, or every player that may play it) need: ``InitTracker``
    and the episode length (``step_count``), each player's recurrent state primers, its masked
    view of the opponent; then, for training, the sparse reward of ``reward_group`` (``reward``
    of :data:`LEARNER_REWARDS`: its outcome, +1 win, -1 loss or tie; or ``gym_compete``, 0.01 x
    its goal reward) and, with ``episode_coin`` (a probability), the per-episode coin
    :data:`CHOICE_KEY` of an opponent mixture (key -> probability: one coin per key, in that
    order); seeded last. ``env_kwargs`` go to
    :func:`~torchrl_adv.envs.make_env` (``backend``, ``nthread``, ``episode_limit``, ...)."""
    game = game_name(game)
    base = make_env(game, num_envs=num_envs, **env_kwargs)
    transforms = [InitTracker(), StepCounter(update_done=False)]
    for group, group_players in players.items():
        for player in [group_players] if isinstance(group_players, Contestant) else group_players:
            transforms += player.policy.primers()
            if player.mask:
                transforms.append(mask_opponent(base, group, kind=player.mask))
    if reward not in LEARNER_REWARDS:
        raise ValueError(f"unknown learner reward {reward!r}; choose from "
                         f"{', '.join(LEARNER_REWARDS)}")
    if reward_group is not None and reward == "gym_compete":
        transforms.append(GoalReward(reward_group))
    elif reward_group is not None:
        transforms.append(OutcomeReward(reward_group, GAMES[game].groups.index(reward_group)))
    coins = ({CHOICE_KEY: episode_coin} if isinstance(episode_coin, (int, float))
             else dict(episode_coin or {}))
    transforms += [EpisodeCoin(key, p=p) for key, p in coins.items()]
    env = TransformedEnv(base, Compose(*transforms))
    env.set_seed(seed)
    return env


def joint_policy(players: dict[str, Contestant]) -> TensorDictSequential:
    """All players' actors as one module (each reads and writes its own group's keys)."""
    return TensorDictSequential(*(p.policy.actor for p in players.values()))


@dataclasses.dataclass
class MatchResult:
    """Outcomes of finished episodes: winner (player index, -1 tie) and length of each."""

    groups: tuple[str, str]
    winners: np.ndarray
    lengths: np.ndarray

    def wins(self, group: str) -> int:
        return int(np.sum(self.winners == self.groups.index(group)))

    @property
    def ties(self) -> int:
        return int(np.sum(self.winners == -1))

    @property
    def episodes(self) -> int:
        return len(self.winners)


class _Tally:
    """Counts finished episodes with the same quota for every sub-env, so that short episodes
    are not over-represented, whatever order they end in. (The collector's trajectory ids
    number episodes across sub-envs, in the order they start: they do not say which are a
    sub-env's first ``quota``, its count of ended episodes does.)"""

    def __init__(self, episodes: int, n_envs: int, groups, progress: bool):
        self.quota = np.full(n_envs, episodes // n_envs) + (np.arange(n_envs) < episodes % n_envs)
        self.finished = np.zeros(n_envs, np.int64)
        self.groups, self.winners, self.lengths = tuple(groups), [], []
        self.bar = tqdm(total=episodes, desc="episodes", disable=not progress, leave=False)

    def add(self, data) -> None:
        """Count the episodes ending in ``data`` (sub-envs × steps, or sub-envs)."""
        n = len(self.quota)
        done = data["next", "done"].reshape(n, -1).cpu().numpy()
        ended_before = self.finished[:, None] + np.cumsum(done, axis=1) - done
        counted = done & (ended_before < self.quota[:, None])
        self.winners.append(data["next", "winner"].reshape(n, -1).cpu().numpy()[counted])
        self.lengths.append(data["next", "step_count"].reshape(n, -1).cpu().numpy()[counted])
        self.finished += counted.sum(1)
        self.bar.update(int(counted.sum()))

    @property
    def complete(self) -> bool:
        return bool((self.finished >= self.quota).all())

    def result(self) -> MatchResult:
        self.bar.close()
        return MatchResult(self.groups, np.concatenate(self.winners),
                           np.concatenate(self.lengths))


def _exploration(deterministic: bool) -> ExplorationType:
    return ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM


def _tally(collector, tally: _Tally) -> MatchResult:
    """Count the collector's batches until every sub-env has played its quota."""
    try:
        for data in collector:
            tally.add(data)
            if tally.complete:
                break
    finally:
        collector.shutdown()
    return tally.result()


def match_collector(env, policy, *, deterministic: bool = False,
                    steps_per_batch: int = 64) -> Collector:
    """TorchRL's collector playing ``policy`` in ``env`` without end: batches of
    ``steps_per_batch`` steps of every sub-env (sub-envs × steps), each step with its episode's
    ``("collector", "traj_ids")``. Building it runs the policy once; that draw is taken from a
    forked generator, so that the games play as they would without it."""
    n = int(np.prod(env.batch_size))
    with torch.random.fork_rng():
        return Collector(env, policy, frames_per_batch=n * steps_per_batch, total_frames=-1,
                         exploration_type=_exploration(deterministic))


@torch.no_grad()
def play(env, policy, episodes: int, groups: tuple[str, str], *, deterministic: bool = False,
         progress: bool = True, steps_per_batch: int = 64) -> MatchResult:
    """Play ``episodes`` episodes in ``env`` (the same number in every sub-env) with TorchRL's
    collector and return their outcomes; ``groups`` are the game's groups in player order."""
    collector = match_collector(env, policy, deterministic=deterministic,
                                steps_per_batch=steps_per_batch)
    return _tally(collector, _Tally(episodes, int(np.prod(env.batch_size)), groups, progress))


def play_in_workers(game: str, players: dict[str, Contestant], episodes: int, *, num_envs: int,
                    num_workers: int, seed: int = 0, deterministic: bool = False,
                    progress: bool = False, steps_per_batch: int = 64,
                    env_kwargs: dict | None = None) -> MatchResult:
    """Like :func:`play`, with ``num_workers`` processes each stepping ``num_envs`` games and
    running a copy of the players (TorchRL's ``MultiSyncCollector``): all cores play."""
    make = functools.partial(make_match_env, game_name(game), players, num_envs=num_envs,
                             seed=seed, **(env_kwargs or {}))
    collector = start_workers(lambda: MultiSyncCollector(
        [make] * num_workers, joint_policy(players),
        frames_per_batch=num_workers * num_envs * steps_per_batch, total_frames=-1,
        exploration_type=_exploration(deterministic), cat_results="stack"))
    collector.set_seed(seed)
    return _tally(collector, _Tally(episodes, num_workers * num_envs,
                                    GAMES[game_name(game)].groups, progress))


def publish_policy(checkpoint: str | os.PathLike, game: str, name: str,
                   library: str | os.PathLike, *, replaces: str | None = None) -> Path:
    """Copy a trained policy into the library under ``name`` (atomically), so that every
    pipeline can name it: ``opponent=Adv1``, ``victim=ZooSV1``. A different policy already
    published under that name is replaced only if ``replaces`` is its digest
    (:func:`~.players.file_digest`: the one a run was allowed to replace when it started); else
    ``FileExistsError``. The same policy there already is left as it is."""
    target = library_path(game, name, library)
    if target.is_file():
        there = file_digest(target)
        if there == file_digest(checkpoint):
            return target
        if there != replaces:
            raise FileExistsError(f"{target} holds another published policy ({there}); it is "
                                  "not replaced")
    with open(checkpoint, "rb") as source, atomic_write(target) as partial:
        shutil.copyfileobj(source, partial)
    return target


def play_pairing(game: str, players: dict[str, Contestant], episodes: int, *, num_envs: int = 16,
                 num_workers: int = 1, seed: int = 0, deterministic: bool = False,
                 progress: bool = False, env_kwargs: dict | None = None) -> MatchResult:
    """Play ``episodes`` episodes between ``players`` (in worker processes if
    ``num_workers > 1``); ``env_kwargs``: :func:`make_match_env`'s options (backend, ...)."""
    if num_workers > 1:
        return play_in_workers(game, players, episodes, num_envs=num_envs,
                               num_workers=num_workers, seed=seed, deterministic=deterministic,
                               progress=progress, env_kwargs=env_kwargs)
    env = make_match_env(game, players, num_envs=num_envs, seed=seed, **(env_kwargs or {}))
    try:
        return play(env, joint_policy(players), episodes, GAMES[game_name(game)].groups,
                    deterministic=deterministic, progress=progress)
    finally:
        env.close(raise_if_closed=False)


def evaluation_copy(policy: AgentPolicy) -> AgentPolicy:
    """A frozen copy on the CPU, in eval mode, of a policy being trained (wherever it is), to
    play evaluation games with; the original is left as it is. (A baseline has no network.)"""
    clone = copy.deepcopy(policy)
    if clone.network is not None:
        clone.network.to("cpu").eval().requires_grad_(False)
    return clone
