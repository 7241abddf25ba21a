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
  weighs it like the +-1 outcome reward. ``shaping_value="raw"`` uses the de-normalised value.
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

* ``"victim_novelty"``: how new the victim's activations are (the curiosity-driven attacks:
  novelty of the victim's internal state; here random network distillation, Burda et al. 2019,
  on the activations the victim's actor writes during collection, ``(victim group,
  "activations")``). A fixed random network ``f`` and a predictor ``g`` trained to match it on
  every batch; the novelty of an activation ``x`` (standardised by running statistics) is
  ``e(x) = mean((g(x) - f(x))**2)``, and step ``t`` earns ``novelty_coef * alpha(frames) *
  e(x_{t+1}) / std(e)`` for the state it led to (0 where the episode or the batch ends there),
  ``alpha`` 1, or linear from 1 to 0 over ``novelty_anneal_frames``; ``std(e)`` the running
  std of every ``e`` seen. Its state (both networks, the predictor's optimiser, the statistics)
  is part of the checkpoint.

None is a default. The victim is never trained: its value runs under ``torch.no_grad`` and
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
from torchrl_adv.modules.networks import RunningNormalizer, value_heads

SHAPING_KINDS = ("victim_value", "dense_anneal", "victim_novelty")
VALUE_SCALES = ("normalized", "raw")


@dataclasses.dataclass
class ShapingConfig:
    """Which shaping terms the attack adds (``kinds``: the config's ``attack.shaping``; none by
    default), and their settings, each named as its ``attack.<key>`` (the defaults are these;
    the ranges are :class:`~torchrl_adv.pipelines.settings.AttackSettings`', checked here)."""

    kinds: tuple[str, ...] = ()
    shaping_coef: float = 1.0           # victim_value: F = coef * (gamma Phi(s') - Phi(s))
    shaping_value: str = "normalized"   # victim_value: the victim's value before/after its filter
    dense_anneal_frames: int = 5_000_000  # dense_anneal: frames over which alpha goes 1 -> 0
    dense_scale: float = 1000.0         # dense_anneal: the dense reward is divided by this
    novelty_coef: float = 0.1           # victim_novelty: the weight of e / std(e)
    novelty_anneal_frames: int | None = None  # victim_novelty: fade-out frames (None: constant)

    def __post_init__(self):
        from torchrl_adv.pipelines.settings import AttackSettings, allowed_values

        self.kinds = (self.kinds,) if isinstance(self.kinds, str) else tuple(self.kinds)
        allowed = allowed_values(AttackSettings)
        values = {"shaping": list(self.kinds) or None,
                  **{name: getattr(self, name) for name in self.setting_names()}}
        for key, value in values.items():
            if not allowed[key].accepts(value):
                raise ValueError(f"attack.{key} must be {allowed[key].describe()}, got {value!r}")

    @property
    def uses_victim_value(self) -> bool:
        return "victim_value" in self.kinds

    @property
    def uses_victim_activations(self) -> bool:
        return "victim_novelty" in self.kinds

    @classmethod
    def setting_names(cls) -> list[str]:
        """The fields named as their ``attack.<key>`` (all but ``kinds``)."""
        return [field.name for field in dataclasses.fields(cls) if field.name != "kinds"]

    @classmethod
    def from_config(cls, attack_cfg) -> ShapingConfig:
        """From the attack config: ``shaping`` (null, a kind or a list of kinds) and the
        settings of the same names as this class's fields."""
        cfg = dict(attack_cfg)
        return cls(kinds=cfg.get("shaping") or (),
                   **{name: cfg[name] for name in cls.setting_names() if name in cfg})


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


# ---- the novelty of the victim's activations ----------------------------------------------------
NOVELTY_WIDTH = 64        # the random target's and the predictor's output (and hidden) width
NOVELTY_LR = 1e-3         # the predictor's Adam learning rate
NOVELTY_MINIBATCHES = 4   # predictor steps per batch (one pass over it)


def _novelty_mlp(in_dim: int) -> torch.nn.Sequential:
    return torch.nn.Sequential(torch.nn.Linear(in_dim, NOVELTY_WIDTH), torch.nn.ReLU(),
                               torch.nn.Linear(NOVELTY_WIDTH, NOVELTY_WIDTH))


class VictimNovelty(torch.nn.Module):
    """Random network distillation over the victim's activations (``in_dim`` wide): the
    fixed random ``target``, the ``predictor`` trained to match it, the activations' running
    statistics (``inputs``) and the novelty's (``novelty``, for its std)."""

    def __init__(self, in_dim: int):
        super().__init__()
        self.target, self.predictor = _novelty_mlp(in_dim), _novelty_mlp(in_dim)
        self.target.requires_grad_(False)
        self.inputs = RunningNormalizer((in_dim,))
        self.novelty = RunningNormalizer((), min_variance=1e-8)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=NOVELTY_LR)

    def errors(self, activations: torch.Tensor) -> torch.Tensor:
        """``e(x) = mean((g(x) - f(x))**2)`` of each activation ``[..., in_dim]`` -> ``[...]``."""
        x = self.inputs(activations.float())
        return (self.predictor(x) - self.target(x)).square().mean(-1)

    def train_predictor(self, activations: torch.Tensor) -> None:
        """One pass of :data:`NOVELTY_MINIBATCHES` Adam steps over ``activations``
        ``[n, in_dim]``, in a random order."""
        order = torch.randperm(activations.shape[0], device=activations.device)
        for idx in order.split(max(1, activations.shape[0] // NOVELTY_MINIBATCHES)):
            loss = self.errors(activations[idx]).mean()
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()

    def full_state(self) -> dict:
        return {"modules": self.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_full_state(self, state: dict) -> None:
        self.load_state_dict(state["modules"])
        self.optimizer.load_state_dict(state["optimizer"])


def victim_novelty_shaping(data: TensorDictBase, novelty: VictimNovelty, victim_group: str, *,
                           frames: int, coef: float,
                           anneal_frames: int | None = None) -> torch.Tensor:
    """``coef * alpha(frames) * e(x_{t+1}) / std(e)`` of each step ``[..., T, 1]``, 0 where
    the next step starts a new episode or is past the batch; then the statistics take this
    batch and the predictor trains on it (see :class:`VictimNovelty`)."""
    activations = data.get((victim_group, "activations"), None)
    if activations is None:
        raise KeyError(f"({victim_group!r}, 'activations') is not in the batch: build the "
                       "victim with activations=True")
    is_init = data.get("is_init")
    novelty.to(activations.device)
    flat = activations.reshape(-1, activations.shape[-1])
    novelty.inputs.update(flat)
    with torch.no_grad():
        errors = novelty.errors(activations)
    novelty.novelty.update(errors)
    scaled = errors / novelty.novelty.std.to(errors.dtype)
    term = torch.zeros_like(is_init, dtype=scaled.dtype)
    term[..., :-1, 0] = torch.where(is_init[..., 1:, 0], 0.0, scaled[..., 1:])
    alpha = 1.0 if anneal_frames is None else dense_anneal_weight(frames, anneal_frames)
    with torch.enable_grad():
        novelty.train_predictor(flat)
    return coef * alpha * term


# ---- what the PPO loop calls ------------------------------------------------------------------
def shaping_key(group: str, kind: str) -> tuple[str, str, str]:
    """Where :func:`shape_rewards` keeps the term ``kind`` of ``group``."""
    return ("next", group, f"{kind}_shaping")


def shape_rewards(data: TensorDictBase, shaping: ShapingConfig, *, adversary_group: str,
                  gamma: float, frames: int, victim: AgentPolicy | None = None,
                  novelty: VictimNovelty | None = None) -> TensorDictBase:
    """Add the terms of ``shaping`` to ``("next", adversary_group, "reward")`` of ``data`` in
    place (each term also kept at :func:`shaping_key`); returns ``data``.

    ``gamma`` is the PPO discount (potential-based shaping leaves the optimal policy unchanged
    only with the learner's own discount), ``frames`` the frames trained on before this batch,
    ``victim`` the victim (with its value branch) for ``"victim_value"``, ``novelty`` the
    distillation (trained here) for ``"victim_novelty"``."""
    for kind in shaping.kinds:
        if kind == "victim_value":
            if victim is None:
                raise ValueError("victim-value shaping needs the victim")
            term = victim_value_shaping(data, victim, adversary_group, gamma=gamma,
                                        coef=shaping.shaping_coef,
                                        value_scale=shaping.shaping_value)
        elif kind == "victim_novelty":
            if victim is None or novelty is None:
                raise ValueError("victim-novelty shaping needs the victim and its VictimNovelty")
            term = victim_novelty_shaping(data, novelty, victim.group, frames=frames,
                                          coef=shaping.novelty_coef,
                                          anneal_frames=shaping.novelty_anneal_frames)
        else:
            term = annealed_dense_reward(data, adversary_group, frames=frames,
                                         anneal_frames=shaping.dense_anneal_frames,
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
    novelty: VictimNovelty | None = dataclasses.field(default=None, init=False)

    def __post_init__(self):
        if self.shaping.uses_victim_value:
            if self.victim is None:
                raise ValueError("victim-value shaping needs the victim")
            _check_has_value(self.victim)
        if self.shaping.uses_victim_activations:
            if self.victim is None:
                raise ValueError("victim-novelty shaping needs the victim")
            self.novelty = VictimNovelty(self.victim.network.activation_width)

    def __call__(self, data: TensorDictBase, frames: int) -> TensorDictBase:
        return shape_rewards(data, self.shaping, adversary_group=self.adversary_group,
                             gamma=self.gamma, frames=frames, victim=self.victim,
                             novelty=self.novelty)

    def state_dict(self) -> dict:
        """What the shaping has learnt (the novelty's distillation), for the checkpoint; empty
        for the stateless kinds."""
        return {"novelty": self.novelty.full_state()} if self.novelty is not None else {}

    def load_state_dict(self, state: dict) -> None:
        if self.novelty is not None:
            self.novelty.load_full_state(state["novelty"])

    def summary(self, data: TensorDictBase) -> dict[str, float]:
        return shaping_summary(data, self.adversary_group, self.shaping.kinds)
