"""Reward normalisation as the original attack code had it (Stable Baselines' ``VecNormalize``).

``ppo.loss.reward_norm=return_std``: every game keeps its discounted return ``R <- gamma R + r``
(set to 0 after the step that ends an episode); the running mean and variance of ``R`` are
updated with every step's returns of all games (Chan et al.'s parallel update, starting from
mean 0, variance 1 and a count of 1e-4), and the learner trains on
``clip(r / sqrt(var + 1e-8), -clip, clip)``. Normalising a collected batch step after step in
time order gives the numbers the wrapper gives during collection: the reward never reaches the
acting policy. The returns are carried from batch to batch (and in the checkpoint).
"""

from __future__ import annotations

import torch

REWARD_NORMS = ("none", "return_std")
INITIAL_COUNT = 1e-4  # RunningMeanStd's epsilon: the prior's weight
EPSILON = 1e-8        # VecNormalize's epsilon under the square root


class ReturnStdNormalizer:
    """Divides rewards by the running std of the discounted return, clipped at ``+-clip``."""

    def __init__(self, gamma: float, clip: float = 10.0):
        self.gamma, self.clip = float(gamma), float(clip)
        self.mean = torch.zeros((), dtype=torch.float64)
        self.var = torch.ones((), dtype=torch.float64)
        self.count = torch.tensor(INITIAL_COUNT, dtype=torch.float64)
        self.returns: torch.Tensor | None = None  # one per game, [N]

    def _update(self, returns: torch.Tensor) -> None:
        batch_mean, batch_var = returns.mean(), returns.var(unbiased=False)
        batch_count = returns.numel()
        delta, total = batch_mean - self.mean, self.count + batch_count
        m2 = (self.var * self.count + batch_var * batch_count
              + delta.square() * self.count * batch_count / total)
        self.mean, self.var, self.count = self.mean + delta * batch_count / total, m2 / total, total

    @torch.no_grad()
    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """The normalised rewards of a batch ``[N, T, 1]`` of ``N`` games' consecutive steps
        (``done``: the step ended its game's episode)."""
        if reward.dim() != 3 or reward.shape[-1] != 1:
            raise ValueError(f"rewards must be [games, steps, 1], got {tuple(reward.shape)}")
        rewards = reward.squeeze(-1).to(torch.float64)
        ends = done.reshape(rewards.shape)
        if self.returns is None:
            self.returns = torch.zeros(rewards.shape[0], dtype=torch.float64)
        if self.returns.shape[0] != rewards.shape[0]:
            raise ValueError(f"the batch holds {rewards.shape[0]} games, the normaliser's "
                             f"returns {self.returns.shape[0]}")
        returns = self.returns.to(rewards.device)
        normalized = torch.empty_like(rewards)
        for t in range(rewards.shape[1]):
            returns = self.gamma * returns + rewards[:, t]
            self._update(returns.cpu())
            std = (self.var + EPSILON).sqrt().to(rewards.device)
            normalized[:, t] = (rewards[:, t] / std).clamp(-self.clip, self.clip)
            returns = torch.where(ends[:, t], torch.zeros_like(returns), returns)
        self.returns = returns.cpu()
        return normalized.unsqueeze(-1).to(reward.dtype)

    @property
    def std(self) -> float:
        return float((self.var + EPSILON).sqrt())

    def state_dict(self) -> dict:
        return {"mean": self.mean, "var": self.var, "count": self.count, "returns": self.returns}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.var, self.count = state["mean"], state["var"], state["count"]
        self.returns = state["returns"]
