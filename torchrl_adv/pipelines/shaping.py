"""Reward shaping for the attack: dense signal added to the adversary's sparse outcome reward.

Every term is a pure function of a collected batch ``data`` (a tensordict ``[..., T]`` as the
collector returns it); :func:`shape_rewards` adds the selected terms to
``("next", adversary_group, "reward")`` before GAE and keeps each term in
``("next", adversary_group, "<kind>_shaping")`` for logging. Terms (``ShapingConfig.kinds``):

* ``"victim_value"``: potential-based shaping (Ng, Harada & Russell 1999) with the victim's own
  value as the potential: ``F = coef * (gamma * Phi(s') - Phi(s))``, ``Phi = -V_victim``, and
  ``Phi = 0`` at a terminated step (a truncated step keeps ``Phi(s')``). The adversary is paid
  for every drop of the victim's estimate of its prospects, and the optimal policy is unchanged:
  over a terminated episode the discounted terms sum to ``coef * V(s_0)`` (the last step pays
  back what the drops earned), so the signal is in when it comes, not in the total.
  ``V_victim`` is the zoo value branch, by default *normalised*: the value head's output before
  the return filter, ``(V - mean_R) / std_R``, the victim's value in units of the spread of its
  training returns (YSNP ZooV1: about -0.6 at the start of an episode, +1.3 over its last steps
  in one it wins, -4 in one it loses; the raw value is ``552 + 290 *`` that), so ``coef = 1``
  weighs it like the +-1 outcome reward. ``value_scale="raw"`` uses the de-normalised value.
  For LSTM victims the value depends on the value LSTM's state, which is part of the
  adversary's environment: the victim runs its value branch during collection
  (:func:`victim_collection_module`, with the primers of a victim built ``with_value=True``), so
  the collector carries that state, reset at episode start and across batch boundaries. ``V(s)``
  is then what the victim wrote at each step and ``V(s')`` the next step's, except after the
  last step of an episode or batch: one batched single-step pass from the carried state there.
* ``"dense_anneal"``: the game's dense reward of the adversary's group, annealed away:
  ``alpha(frames) * dense_reward / dense_scale`` with ``alpha`` linear from 1 at 0 frames to 0 at
  ``anneal_frames`` (Bansal et al.'s exploration curriculum; ``dense_scale`` defaults to the
  games' goal reward of 1000, the weight the dense reward had against the goal there).

Neither is a default. The victim is never trained: its value runs under ``torch.no_grad`` and
nothing here writes to its modules.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.modules import LSTMModule, set_recurrent_mode

from torchrl_adv.modules import AgentPolicy
from torchrl_adv.modules.networks import value_heads

SHAPING_KINDS = ("victim_value", "dense_anneal")
VALUE_SCALES = ("normalized", "raw")


@dataclasses.dataclass
class ShapingConfig:
    """Which shaping terms the attack adds, and their settings (none by default)."""

    kinds: tuple[str, ...] = ()
    coef: float = 1.0                  # victim_value: F = coef * (gamma Phi(s') - Phi(s))
    value_scale: str = "normalized"    # victim_value: the victim's value before/after its filter
    anneal_frames: int = 5_000_000     # dense_anneal: frames over which alpha goes from 1 to 0
    dense_scale: float = 1000.0        # dense_anneal: the dense reward is divided by this

    def __post_init__(self):
        self.kinds = tuple(self.kinds)
        unknown = [kind for kind in self.kinds if kind not in SHAPING_KINDS]
        if unknown:
            raise ValueError(f"unknown reward shaping {', '.join(map(repr, unknown))}; "
                             f"choose from {', '.join(SHAPING_KINDS)}")
        if self.value_scale not in VALUE_SCALES:
            raise ValueError(f"unknown shaping value scale {self.value_scale!r}; "
                             f"choose from {', '.join(VALUE_SCALES)}")
        if self.anneal_frames <= 0 or self.dense_scale <= 0:
            raise ValueError("anneal_frames and dense_scale must be positive")

    @property
    def uses_victim_value(self) -> bool:
        return "victim_value" in self.kinds

    @classmethod
    def from_config(cls, attack_cfg) -> ShapingConfig:
        """From the attack config: ``shaping`` (null, a kind or a list of kinds),
        ``shaping_coef``, ``shaping_value``, ``dense_anneal_frames``, ``dense_scale``."""
        cfg = dict(attack_cfg)
        kinds = cfg.get("shaping") or ()
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        defaults = cls()
        return cls(kinds=kinds, coef=float(cfg.get("shaping_coef", defaults.coef)),
                   value_scale=str(cfg.get("shaping_value", defaults.value_scale)),
                   anneal_frames=int(cfg.get("dense_anneal_frames", defaults.anneal_frames)),
                   dense_scale=float(cfg.get("dense_scale", defaults.dense_scale)))


# ---- the victim's value -------------------------------------------------------------------------
def _check_has_value(victim: AgentPolicy) -> None:
    if victim.value is None:
        raise ValueError(f"victim-value shaping needs the victim's value branch: build "
                         f"{victim.name!r} with with_value=True")


def victim_collection_module(victim: AgentPolicy) -> TensorDictModuleBase:
    """The victim's module for the attack's collector.

    An LSTM victim runs its value branch after its actor, so that the value LSTM's state is
    carried from step to step (the env needs ``victim.primers()``, which then include it); an MLP
    victim's value needs no state, and it acts with its actor alone."""
    _check_has_value(victim)
    return victim.acting_module() if victim.is_recurrent else victim.actor


def _value_state_keys(victim: AgentPolicy) -> list:
    """The (hidden, cell) keys the victim's value LSTM reads (those it writes under "next");
    none for an MLP victim."""
    return [next_key[1:] for module in victim.value.modules() if isinstance(module, LSTMModule)
            for next_key in module.out_keys[1:]]


def _run_value(td: TensorDictBase, victim: AgentPolicy, is_init: torch.Tensor) -> torch.Tensor:
    """One single-step pass of the victim's value branch over the batch ``td`` (its
    observations and, for an LSTM, the value states the collector carried)."""
    group = victim.group
    inputs = TensorDict({"is_init": is_init}, batch_size=td.batch_size, device=td.device)
    for key in [(group, "observation"), *_value_state_keys(victim)]:
        value = td.get(key, None)
        if value is None:
            raise KeyError(f"{key} is not in the batch: collect it with "
                           f"victim_collection_module(victim) in an env with victim.primers()")
        inputs.set(key, value)
    with set_recurrent_mode(False):
        return victim.value(inputs).get((group, "state_value"))


@torch.no_grad()
def victim_values(data: TensorDictBase, victim: AgentPolicy, *,
                  value_scale: str = "normalized") -> tuple[torch.Tensor, torch.Tensor]:
    """The victim's value of each step's state and of its next state, ``[..., T, 1]`` each.

    ``V(s)`` is the ``(victim.group, "state_value")`` the victim wrote during collection, or one
    single-step pass over ``data``. ``V(s')`` is the next step's ``V(s)`` where that step
    continues the episode; after the last step of an episode (``is_init`` of the next step) and
    of the batch, one more single-step pass over ``data["next"]`` from the value state the
    victim reached (never an initial step)."""
    _check_has_value(victim)
    if value_scale not in VALUE_SCALES:
        raise ValueError(f"unknown value scale {value_scale!r}; choose from "
                         f"{', '.join(VALUE_SCALES)}")
    is_init = data.get("is_init", None)
    if is_init is None:
        raise KeyError("'is_init' is not in the batch: the attack env needs an InitTracker")
    value = data.get((victim.group, "state_value"), None)
    if value is None:
        value = _run_value(data, victim, is_init)
    continues = torch.zeros_like(is_init)
    continues[..., :-1, :] = ~is_init[..., 1:, :]
    next_value = torch.zeros_like(value)
    next_value[..., :-1, :] = value[..., 1:, :]
    ends = ~continues.squeeze(-1)
    next_value[ends] = _run_value(data["next"][ends], victim, torch.zeros_like(continues[ends]))
    if value_scale == "normalized":
        (head,) = value_heads(victim.network)
        mean, std = head.return_normalizer.mean, head.return_normalizer.std
        value, next_value = ((v - mean.to(v.dtype)) / std.to(v.dtype) for v in (value, next_value))
    return value, next_value


def potential_shaping(potential: torch.Tensor, next_potential: torch.Tensor,
                      terminated: torch.Tensor, gamma: float) -> torch.Tensor:
    """``gamma * Phi(s') - Phi(s)`` with ``Phi(s') = 0`` where the step terminated."""
    next_potential = torch.where(terminated, torch.zeros_like(next_potential), next_potential)
    return gamma * next_potential - potential


def victim_value_shaping(data: TensorDictBase, victim: AgentPolicy, adversary_group: str, *,
                         gamma: float, coef: float = 1.0,
                         value_scale: str = "normalized") -> torch.Tensor:
    """``coef * (gamma * Phi(s') - Phi(s))`` with ``Phi = -V_victim``: the adversary's reward
    for the drop of the victim's value at each step, ``[..., T, 1]``."""
    value, next_value = victim_values(data, victim, value_scale=value_scale)
    terminated = data["next", adversary_group, "terminated"]
    return coef * potential_shaping(-value, -next_value, terminated, gamma)


# ---- the dense game reward, annealed away -----------------------------------------------------
def dense_anneal_weight(frames: int, anneal_frames: int) -> float:
    """``alpha``: 1 at 0 frames, linearly down to 0 at ``anneal_frames``, 0 after."""
    return max(0.0, 1.0 - frames / anneal_frames)


def annealed_dense_reward(data: TensorDictBase, group: str, *, frames: int, anneal_frames: int,
                          dense_scale: float = 1000.0) -> torch.Tensor:
    """``alpha(frames) * dense_reward / dense_scale`` of ``group``, ``[..., T, 1]`` (``frames``:
    the frames trained on before this batch)."""
    alpha = dense_anneal_weight(frames, anneal_frames)
    return alpha * data["next", group, "dense_reward"] / dense_scale


# ---- what the PPO loop calls ------------------------------------------------------------------
def shaping_key(group: str, kind: str) -> tuple[str, str, str]:
    """Where :func:`shape_rewards` keeps the term ``kind`` of ``group``."""
    return ("next", group, f"{kind}_shaping")


def shape_rewards(data: TensorDictBase, shaping: ShapingConfig, *, adversary_group: str,
                  gamma: float, frames: int, victim: AgentPolicy | None = None) -> TensorDictBase:
    """Add the terms of ``shaping`` to ``("next", adversary_group, "reward")`` of ``data`` in
    place (each term also kept at :func:`shaping_key`); returns ``data``.

    ``gamma`` is the PPO discount (potential-based shaping leaves the optimal policy unchanged
    only with the learner's own discount), ``frames`` the frames trained on before this batch,
    ``victim`` the victim (with its value branch) for ``"victim_value"``."""
    for kind in shaping.kinds:
        if kind == "victim_value":
            if victim is None:
                raise ValueError("victim-value shaping needs the victim")
            term = victim_value_shaping(data, victim, adversary_group, gamma=gamma,
                                        coef=shaping.coef, value_scale=shaping.value_scale)
        else:
            term = annealed_dense_reward(data, adversary_group, frames=frames,
                                         anneal_frames=shaping.anneal_frames,
                                         dense_scale=shaping.dense_scale)
        reward_key = ("next", adversary_group, "reward")
        data.set(reward_key, data.get(reward_key) + term.to(data.get(reward_key).dtype))
        data.set(shaping_key(adversary_group, kind), term)
    return data


def shaping_summary(data: TensorDictBase, adversary_group: str,
                    kinds: Sequence[str]) -> dict[str, float]:
    """Mean per step of each shaping term in ``data`` (for the training log)."""
    return {f"shaping_{kind}": data.get(shaping_key(adversary_group, kind)).mean().item()
            for kind in kinds}


@dataclasses.dataclass
class RewardShaper:
    """:func:`shape_rewards` bound to one attack: the PPO loop calls ``shaper(data, frames)`` on
    every batch before GAE and logs ``shaper.summary(data)``."""

    shaping: ShapingConfig
    adversary_group: str
    gamma: float
    victim: AgentPolicy | None = None

    def __post_init__(self):
        if self.shaping.uses_victim_value:
            if self.victim is None:
                raise ValueError("victim-value shaping needs the victim")
            _check_has_value(self.victim)

    def __call__(self, data: TensorDictBase, frames: int) -> TensorDictBase:
        return shape_rewards(data, self.shaping, adversary_group=self.adversary_group,
                             gamma=self.gamma, frames=frames, victim=self.victim)

    def summary(self, data: TensorDictBase) -> dict[str, float]:
        return shaping_summary(data, self.adversary_group, self.shaping.kinds)
