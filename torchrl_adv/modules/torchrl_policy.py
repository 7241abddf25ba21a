"""A policy trained anywhere with TorchRL, read from its saved weights and played frozen.

The file is what ``torch.save(actor.state_dict(), path)`` writes for the actor of TorchRL's
tutorials: ``torchrl.modules.MLP`` → ``NormalParamExtractor`` in a ``TensorDictModule``, in a
``ProbabilisticActor`` with a ``TanhNormal`` (or ``IndependentNormal``) distribution; any
wrapping prefix of the keys is accepted (``module.0.module.0.``). The file is read with
``torch.load(weights_only=True)``, which runs no code from it; the network is rebuilt from the
architecture the config names (:class:`Architecture`, ``zoo.architecture``). Actions are in the
games' ``[-1, 1]`` (a foreign game maps them onto its scenario's range, as the TanhNormal's
``low`` / ``high`` did). With ``activations=True`` the actor also writes
``(group, "activations")``: the outputs of the hidden layers' activations, concatenated, as the
zoo's MLP policies do.
"""

from __future__ import annotations

import dataclasses
import os

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, NormalParamExtractor, TensorDictModuleBase
from tensordict.nn.probabilistic import interaction_type
from torch import nn
from torchrl.modules import MLP, TanhNormal

from torchrl_adv.modules.checkpoints import PolicyCheckpointError
from torchrl_adv.modules.policies import AgentPolicy, _act_gaussian
from torchrl_adv.modules.zoo import check_group

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
DISTRIBUTIONS = ("tanh_normal", "normal")


@dataclasses.dataclass(frozen=True)
class Architecture:
    """The saved actor's network: ``torchrl.modules.MLP(num_cells=..., activation_class=...)``
    giving ``2 * act_dim`` outputs, split by ``NormalParamExtractor`` into loc and scale, and
    the action distribution (``tanh_normal``: ``TanhNormal(low=-1, high=1)``; ``normal``: a
    Gaussian whose samples are the actions)."""

    num_cells: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    distribution: str = "tanh_normal"

    @classmethod
    def from_config(cls, config) -> Architecture:
        config = dict(config)
        unknown = sorted(set(config) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"zoo.architecture has no key {unknown[0]!r}; its keys: "
                             "num_cells, activation, distribution")
        architecture = cls(**{**config, "num_cells": tuple(config.get("num_cells", (64, 64)))})
        if architecture.activation not in ACTIVATIONS:
            raise ValueError(f"zoo.architecture.activation must be one of "
                             f"{', '.join(ACTIVATIONS)}, got {architecture.activation!r}")
        if architecture.distribution not in DISTRIBUTIONS:
            raise ValueError(f"zoo.architecture.distribution must be one of "
                             f"{', '.join(DISTRIBUTIONS)}, got {architecture.distribution!r}")
        return architecture

    def build(self, obs_dim: int, act_dim: int) -> nn.Sequential:
        return nn.Sequential(
            MLP(in_features=obs_dim, out_features=2 * act_dim, num_cells=list(self.num_cells),
                activation_class=ACTIVATIONS[self.activation]),
            NormalParamExtractor())


def _strip_prefix(state: dict, expected: dict, path: str) -> dict:
    """``state`` with the wrapping prefix of its keys removed, so that they are ``expected``'s
    keys; an error naming both key sets if no prefix does it."""
    first = next(iter(expected))
    for key in state:
        if key.endswith(first):
            prefix = key[:-len(first)]
            if {prefix + k for k in expected} == set(state):
                return {k[len(prefix):]: v for k, v in state.items()}
    raise PolicyCheckpointError(
        f"{path}: its weights {sorted(state)[:6]} do not fit the architecture named in "
        f"zoo.architecture, which has {sorted(expected)}: name the saved actor's num_cells, "
        "activation and distribution")


def read_weights(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a saved state dict, read with ``weights_only=True`` (no code runs)."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as error:  # an unsafe pickle, or damage: refused either way
        raise PolicyCheckpointError(
            f"{path} cannot be read as weights only ({type(error).__name__}: "
            f"{str(error).splitlines()[0]}); a saved policy must be a state dict "
            "(torch.save(actor.state_dict(), path)), which runs no code when read") from None
    if not isinstance(state, dict) or not state or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise PolicyCheckpointError(f"{path} is not a state dict of tensors "
                                    "(torch.save(actor.state_dict(), path))")
    return dict(state)


class SavedActor(TensorDictModuleBase):
    """A saved TorchRL actor's network, frozen, acting for ``group``: writes ``loc``,
    ``scale``, ``action``, ``action_log_prob`` (and ``activations``)."""

    def __init__(self, network: nn.Sequential, group: str, distribution: str,
                 activations: bool = False):
        super().__init__()
        self.network, self.group = network, group
        self.distribution, self.activations = distribution, activations
        self.in_keys = [(group, "observation")]
        self.out_keys = [(group, k) for k in ("loc", "scale", "action", "action_log_prob",
                                              *(["activations"] if activations else []))]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        hidden, x = [], tensordict.get((self.group, "observation"))
        mlp, extractor = self.network
        for layer in mlp:
            x = layer(x)
            if not isinstance(layer, nn.Linear):
                hidden.append(x)
        loc, scale = extractor(x)
        if self.distribution == "normal":
            action, log_prob = _act_gaussian(loc, scale)
        else:
            dist = TanhNormal(loc, scale, low=-1.0, high=1.0)
            action = dist.deterministic_sample if _deterministic() else dist.sample()
            log_prob = dist.log_prob(action)
        group = self.group
        tensordict.set((group, "loc"), loc)
        tensordict.set((group, "scale"), scale)
        tensordict.set((group, "action"), action)
        tensordict.set((group, "action_log_prob"), log_prob)
        if self.activations:
            tensordict.set((group, "activations"), torch.cat(hidden, -1))
        return tensordict


def _deterministic() -> bool:
    return interaction_type() in (InteractionType.DETERMINISTIC, InteractionType.MEAN,
                                  InteractionType.MODE)


def load_torchrl_policy(path: str | os.PathLike, game: str, group: str, architecture,
                        *, activations: bool = False) -> AgentPolicy:
    """The frozen player of the TorchRL actor saved at ``path`` for ``group`` of ``game``,
    its network rebuilt from ``architecture`` (an :class:`Architecture` or its config)."""
    spec = check_group(game, group)
    if not isinstance(architecture, Architecture):
        architecture = Architecture.from_config(architecture)
    network = architecture.build(spec.observation_dim_of(group), spec.act_dim)
    state = _strip_prefix(read_weights(path), network.state_dict(), str(path))
    try:
        network.load_state_dict(state)
    except RuntimeError as error:
        raise PolicyCheckpointError(
            f"{path} does not fit the {group} of {game} with zoo.architecture "
            f"{dataclasses.asdict(architecture)}: {str(error).splitlines()[-1].strip()}"
        ) from None
    network.requires_grad_(False).eval()
    actor = SavedActor(network, group, architecture.distribution, activations)
    return AgentPolicy(game=game, group=group, name=str(path), actor=actor)

