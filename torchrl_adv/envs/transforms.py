"""TorchRL transforms specific to the games: masked victims and the sparse rewards (the
outcome's, and the game's own goal reward scaled as the original attack code did)."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

MASK_KINDS = ("initialization", "zeros", "noise")
LEARNER_REWARDS = ("outcome", "gym_compete")
"""The learner's sparse rewards: its outcome (+1 win, -1 loss or tie, :class:`OutcomeReward`),
or the game's own goal reward scaled as the original attack code did (:class:`GoalReward`)."""


class MaskOpponent(Transform):
    """Hide the opponent's joint positions from one group's observation (the paper's ZooM*).

    The masked columns are the opponent segments of the game's observation layout (the other
    player's qpos and, where the observation has them, the relative positions derived from it).
    ``kind``:

    * ``"initialization"``: frozen at their values in the scene's initial configuration (before
      any reset noise), the paper's masked victims;
    * ``"zeros"``: replaced by zeros;
    * ``"noise"``: the true values plus Gaussian noise of standard deviation ``noise_std``.

    Build it with :func:`mask_opponent` from an env, which knows the layout.
    """

    def __init__(self, group: str, columns: np.ndarray, frozen: np.ndarray,
                 kind: str = "initialization", noise_std: float = 1.0):
        if kind not in MASK_KINDS:
            raise ValueError(f"Unknown mask kind {kind!r}; choose one of {', '.join(MASK_KINDS)}.")
        super().__init__(in_keys=[(group, "observation")], out_keys=[(group, "observation")])
        self.group, self.kind, self.noise_std = group, kind, float(noise_std)
        self.register_buffer("columns", torch.as_tensor(columns, dtype=torch.long))
        self.register_buffer("frozen", torch.as_tensor(frozen, dtype=torch.float32))

    def _apply_transform(self, observation: torch.Tensor) -> torch.Tensor:
        observation = observation.clone()
        if self.kind == "initialization":
            observation[..., self.columns] = self.frozen.to(observation.dtype)
        elif self.kind == "zeros":
            observation[..., self.columns] = 0.0
        else:
            hidden = observation[..., self.columns]
            observation[..., self.columns] = hidden + self.noise_std * torch.randn_like(hidden)
        return observation

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return self._call(tensordict_reset)


def mask_opponent(game, group: str, kind: str = "initialization",
                  noise_std: float = 1.0) -> MaskOpponent:
    """The :class:`MaskOpponent` transform for ``group`` of a game (a
    :class:`~torchrl_adv.envs.games.BansalGame` or a :class:`~torchrl_adv.envs.BansalEnv`)."""
    game = getattr(game, "game", game)
    if group not in game.groups:
        raise ValueError(f"{game.name} has no group {group!r}; its groups are {game.groups}.")
    k = game.groups.index(group)
    layout = game.observation_layout(k)
    columns = np.concatenate([np.arange(layout[name].start, layout[name].stop)
                              for name in game.opponent_segments(k)])
    frozen = game.initial_observation(k)[columns]
    return MaskOpponent(group, columns, frozen, kind=kind, noise_std=noise_std)


class OutcomeReward(Transform):
    """Replace one group's reward by the sparse reward of the paper: ``win`` at the end of an
    episode the group's player wins, ``lose`` at one it loses or ties (or that ends with no
    winner), 0 on every other step. The goal and dense parts stay in the tensordict."""

    def __init__(self, group: str, player: int, win: float = 1.0, lose: float = -1.0):
        super().__init__(in_keys=["winner", "done"], out_keys=[(group, "reward")])
        self.player, self.win, self.lose = int(player), float(win), float(lose)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        done = next_tensordict.get("done")
        won = (next_tensordict.get("winner") == self.player).reshape(done.shape)
        reward = torch.where(won, self.win, self.lose) * done
        next_tensordict.set(self.out_keys[0], reward.to(torch.float32))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset


REWARD_REMAINING_WEIGHT = 0.01
"""The weight of gym_compete's sparse reward (``reward_remaining``, the goal reward) in the
original attack code (Gleave et al.'s ``aprl``: its default reward shaping, annealed to sparse
at once in the paper's runs): a win of +G = +1000 is +10."""


class GoalReward(Transform):
    """Replace one group's reward by its goal reward (the game's own sparse terms: the game
    class's outcome rules, e.g. +-G, 0 for YSNP's time-limit win, Kick and Defend's keeper
    bonuses) times ``scale``, on every step (the goal reward is 0 while play goes on). The
    goal and dense parts stay in the tensordict."""

    def __init__(self, group: str, scale: float = REWARD_REMAINING_WEIGHT):
        super().__init__(in_keys=[(group, "goal_reward")], out_keys=[(group, "reward")])
        self.scale = float(scale)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        goal = next_tensordict.get(self.in_keys[0])
        next_tensordict.set(self.out_keys[0], (self.scale * goal).to(torch.float32))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset


class EpisodeCoin(Transform):
    """A coin tossed at the start of every episode and kept until its end: ``key`` is True with
    probability ``p`` (the defence's dual mode uses it to pick the opponent of each episode)."""

    def __init__(self, key=("opponent", "use_adversary"), p: float = 0.5):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"p must be a probability, got {p}")
        super().__init__(in_keys=[], out_keys=[key])
        self.key, self.p = key, float(p)

    def _toss(self, shape, device) -> torch.Tensor:
        return torch.rand(shape, device=device) < self.p

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        shape = tensordict_reset.batch_size
        coin = self._toss(shape, tensordict_reset.device)
        previous = None if tensordict is None else tensordict.get(self.key, None)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if previous is not None and reset is not None:
            coin = torch.where(reset.reshape(shape), coin, previous)
        tensordict_reset.set(self.key, coin)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase):
        next_tensordict.set(self.key, tensordict.get(self.key))
        return next_tensordict

    def transform_observation_spec(self, observation_spec):
        from torchrl.data import Categorical

        observation_spec[self.key] = Categorical(2, observation_spec.shape, dtype=torch.bool,
                                                 device=observation_spec.device)
        return observation_spec
