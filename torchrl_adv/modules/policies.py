"""TensorDict policies for every player of the project: zoo agents, baselines, trained agents.

:func:`make_policy` builds an :class:`AgentPolicy` from a zoo name, ``"Rand"``, ``"Zero"`` or
the path of a checkpoint written by :func:`~torchrl_adv.modules.checkpoints.save_policy`, so
trained and released agents are interchangeable. ``g`` below is the group the policy plays.

Actor (``AgentPolicy.actor``, a :class:`torchrl.modules.ProbabilisticActor`; Gaussian with
``scale = exp(logstd)``; samples by default, the mean under
``set_exploration_type(ExplorationType.DETERMINISTIC)``; a frozen policy's actor is a
:class:`GaussianCollectionActor` (MLP) or :class:`LstmCollectionActor`: the same keys, bits
and random draws in one module, without the distribution a loss needs; collectors of a
trainable MLP act with :meth:`AgentPolicy.collection_actor`):

* reads ``(g, "observation")`` ``[..., obs_dim]``;
* writes ``(g, "action")``, ``(g, "loc")``, ``(g, "scale")`` ``[..., act_dim]`` and
  ``(g, "action_log_prob")`` ``[...]``;
* LSTM networks also read ``"is_init"`` (from :class:`torchrl.envs.InitTracker`; it resets the
  state) and ``(g, "policy_h")``, ``(g, "policy_c")`` ``[..., 1, 128]`` (zeros when absent), and
  write ``("next", g, "policy_h")``, ``("next", g, "policy_c")``;
* with ``activations=True``: ``(g, "activations")`` float32 ``[..., 128]`` (MLP: the two tanh
  layers of the policy branch concatenated; LSTM: the fc + ReLU output of the policy branch), and
  for LSTM networks ``(g, "lstm_h")`` ``[..., 128]``, the policy LSTM's output.

Value (``AgentPolicy.value`` with ``with_value=True``): reads ``(g, "observation")`` and writes
``(g, "state_value")`` ``[..., 1]``; LSTM networks also read ``"is_init"``, ``(g, "value_h")``,
``(g, "value_c")`` and write ``("next", g, "value_h")``, ``("next", g, "value_c")``.

Environments running an LSTM policy need :class:`torchrl.envs.InitTracker` and the transforms
of :meth:`AgentPolicy.primers`. LSTM modules run one step at a time by default; wrap training
passes over ``[B, T]`` data in ``torchrl.modules.set_recurrent_mode(True)``.

Baselines ``Rand`` (uniform over the group's control range) and ``Zero`` read
``(g, "observation")`` for its batch shape and write ``(g, "action")`` only.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
)
from tensordict.nn.probabilistic import interaction_type
from torch import nn
from torchrl.envs.transforms import TensorDictPrimer
from torchrl.modules import (
    IndependentNormal,
    LSTMModule,
    ProbabilisticActor,
    ValueOperator,
    recurrent_mode,
)

from torchrl_adv.modules.checkpoints import PolicyCheckpointError, load_policy_checkpoint
from torchrl_adv.modules.networks import (
    MLP_HIDDEN_SIZES,
    LstmPolicyNetwork,
    MlpPolicyNetwork,
    PolicyNetwork,
    network_from_flat,
)
from torchrl_adv.modules.zoo import (
    check_group,
    get_zoo_entry,
    load_zoo_parameters,
    seats_are_one_role,
    zoo_names,
)

BASELINE_NAMES = ("Rand", "Zero")


class UniformRandomAction(nn.Module):
    """Actions uniform in ``[-bound, bound]`` in every dimension (the ``Rand`` baseline)."""

    def __init__(self, act_dim: int, bound: float):
        super().__init__()
        self.act_dim, self.bound = act_dim, bound

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        shape = (*observation.shape[:-1], self.act_dim)
        action = torch.empty(shape, dtype=observation.dtype, device=observation.device)
        return action.uniform_(-self.bound, self.bound)


class ZeroAction(nn.Module):
    """All-zero actions (the ``Zero`` baseline)."""

    def __init__(self, act_dim: int):
        super().__init__()
        self.act_dim = act_dim

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation.new_zeros((*observation.shape[:-1], self.act_dim))


_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def _act_gaussian(loc: torch.Tensor, scale: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The action and its log-probability that :class:`~torchrl.modules.ProbabilisticActor`
    gives for ``IndependentNormal(loc, scale)``, with the same bits: ``loc + eps * scale``, with
    ``eps`` drawn as ``Normal.rsample`` draws it (one ``normal_`` of the loc's shape from the
    global generator), or the loc under a deterministic interaction type; the log-probability
    is ``Independent(Normal).log_prob``'s expression summed over the action."""
    mode = interaction_type()
    if mode in (None, InteractionType.RANDOM):
        eps = torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_()
        action = loc + eps * scale
    elif mode in (InteractionType.DETERMINISTIC, InteractionType.MEAN, InteractionType.MODE):
        action = loc  # the Gaussian's mean, mode and deterministic sample
    else:
        raise NotImplementedError(f"interaction type {mode} of a Gaussian actor")
    log_prob = (-((action - loc) ** 2) / (2 * scale**2) - scale.log() - _LOG_SQRT_2PI).sum(-1)
    return action, log_prob


class GaussianCollectionActor(TensorDictModuleBase):
    """An MLP network's Gaussian actor in one module, for collectors (no loss can use it).

    It reads and writes the keys of the :class:`~torchrl.modules.ProbabilisticActor` that
    :func:`wrap_network` builds on the same network, with the same bits and random draws
    (:func:`_act_gaussian`). It holds the network's modules themselves, so it always acts
    with the learner's current weights."""

    def __init__(self, network: MlpPolicyNetwork, group: str, activations: bool = False):
        super().__init__()
        self.obs_normalizer, self.policy = network.obs_normalizer, network.policy
        self.group, self.activations = group, activations
        self.in_keys = [(group, "observation")]
        self.out_keys = _keys(group, "loc", "scale", *(["activations"] if activations else []),
                              "action", "action_log_prob")

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        group = self.group
        loc, scale, activations = self.policy(
            self.obs_normalizer(tensordict.get((group, "observation"))))
        action, log_prob = _act_gaussian(loc, scale)
        tensordict.set((group, "loc"), loc)
        tensordict.set((group, "scale"), scale)
        if self.activations:
            tensordict.set((group, "activations"), activations)
        tensordict.set((group, "action"), action)
        tensordict.set((group, "action_log_prob"), log_prob)
        return tensordict


class LstmCollectionActor(TensorDictModuleBase):
    """A frozen LSTM network's Gaussian actor in one module for single steps (collectors).

    One step reads and writes what the actor of TorchRL modules (encoder,
    :class:`~torchrl.modules.LSTMModule`, head, ProbabilisticActor) does, with the same bits:
    the state is zeroed where ``"is_init"`` is set (zeros when absent), the ``nn.LSTM`` runs on
    the same ``[N, 1, ·]`` input and ``[1, N, ·]`` state, the action as :func:`_act_gaussian`.
    In recurrent mode (whole sequences) it hands over to that TorchRL actor,
    ``sequence_actor``."""

    def __init__(self, network: LstmPolicyNetwork, sequence_actor: TensorDictModuleBase,
                 group: str, activations: bool = False):
        super().__init__()
        self.obs_normalizer, self.encoder = network.obs_normalizer, network.policy_encoder
        self.lstm, self.head = network.policy_lstm, network.policy_head
        self.sequence_actor = sequence_actor
        self.group, self.activations = group, activations
        self.state_keys = _keys(group, "policy_h", "policy_c")
        self.in_keys = sequence_actor.in_keys
        self.out_keys = sequence_actor.out_keys

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if recurrent_mode():  # our LSTMModules are single-step unless switched
            return self.sequence_actor(tensordict)
        group, shape = self.group, tensordict.shape
        features = self.encoder(self.obs_normalizer(tensordict.get((group, "observation"))))
        steps = features.reshape(-1, 1, features.shape[-1])
        states = [tensordict.get(key, None) for key in self.state_keys]
        if states[0] is None:
            states = [steps.new_zeros((1, steps.shape[0], self.lstm.hidden_size))] * 2
        else:
            is_init = tensordict.get("is_init").reshape(-1, 1, 1)
            states = [state.reshape(-1, 1, state.shape[-1]) for state in states]
            states = [torch.where(is_init, torch.zeros_like(state), state).transpose(0, 1)
                      .contiguous() for state in states]
        output, (hidden, cell) = self.lstm(steps, tuple(states))
        lstm_h = output.reshape(*shape, output.shape[-1])
        loc, scale = self.head(lstm_h)
        action, log_prob = _act_gaussian(loc, scale)
        tensordict.set((group, "loc"), loc)
        tensordict.set((group, "scale"), scale)
        for key, state in zip(self.state_keys, (hidden, cell)):
            tensordict.set(("next", *key),
                           state.transpose(0, 1).reshape(*shape, 1, -1).contiguous())
        if self.activations:
            tensordict.set((group, "activations"), features)
            tensordict.set((group, "lstm_h"), lstm_h)
        tensordict.set((group, "action"), action)
        tensordict.set((group, "action_log_prob"), log_prob)
        return tensordict


@dataclass
class AgentPolicy:
    """A player: its TensorDict actor, optional value module and the network behind them."""

    game: str
    group: str
    name: str
    actor: TensorDictModuleBase
    network: PolicyNetwork | None = None
    value: TensorDictModuleBase | None = None

    def lstm_modules(self) -> list[LSTMModule]:
        """The :class:`LSTMModule` s of the actor and the value module."""
        modules = [self.actor] if self.value is None else [self.actor, self.value]
        return [sub for module in modules for sub in module.modules()
                if isinstance(sub, LSTMModule)]

    @property
    def is_recurrent(self) -> bool:
        return bool(self.lstm_modules())

    def primers(self) -> list[TensorDictPrimer]:
        """Env transforms registering this policy's recurrent state (zero at reset) in env specs.

        They reset on the root ``"_reset"`` key (the games also carry per-group done flags)."""
        primers = [module.make_tensordict_primer() for module in self.lstm_modules()]
        for primer in primers:
            primer.reset_key = "_reset"
        return primers

    def collection_actor(self) -> TensorDictModuleBase:
        """The module a collector acts with: for an MLP network the actor's forward fused in
        one :class:`GaussianCollectionActor` (same outputs and random draws, less plumbing per
        step), else the actor itself. ``actor`` stays what a loss needs."""
        if isinstance(self.actor, GaussianCollectionActor):
            return self.actor
        if isinstance(self.network, MlpPolicyNetwork):
            return GaussianCollectionActor(self.network, self.group,
                                           activations=(self.group, "activations")
                                           in self.actor.out_keys)
        return self.actor

    def acting_module(self) -> TensorDictModuleBase:
        """The module to roll out: the actor, then the value when present, so that the value's
        recurrent state is carried along a rollout too."""
        if self.value is None:
            return self.actor
        return TensorDictSequential(self.actor, self.value)


def _keys(group: str, *names: str) -> list[tuple[str, str]]:
    return [(group, name) for name in names]


def _gaussian_actor(group: str, module: TensorDictSequential) -> ProbabilisticActor:
    return ProbabilisticActor(
        module,
        in_keys={"loc": (group, "loc"), "scale": (group, "scale")},
        out_keys=[(group, "action")],
        distribution_class=IndependentNormal,
        default_interaction_type=InteractionType.RANDOM,
        return_log_prob=True,
        log_prob_key=(group, "action_log_prob"),
    )


def _lstm_module(lstm: nn.LSTM, group: str, input_name: str, output_name: str,
                 state_prefix: str) -> LSTMModule:
    hidden_key, cell_key = (group, f"{state_prefix}_h"), (group, f"{state_prefix}_c")
    return LSTMModule(
        lstm=lstm,
        in_keys=[(group, input_name), hidden_key, cell_key],
        out_keys=[(group, output_name), ("next", *hidden_key), ("next", *cell_key)],
    )


class _FirstOutputs(nn.Module):
    """The first ``count`` outputs of ``module``."""

    def __init__(self, module: nn.Module, count: int):
        super().__init__()
        self.module, self.count = module, count

    def forward(self, *inputs):
        return self.module(*inputs)[:self.count]


def _mlp_modules(network: MlpPolicyNetwork, group: str, activations: bool, with_value: bool,
                 frozen: bool):
    observation = (group, "observation")
    if frozen:
        actor = GaussianCollectionActor(network, group, activations)
    else:
        kept = _keys(group, "loc", "scale", *(["activations"] if activations else []))
        # The branch's outputs beyond ``kept`` are dropped by the module itself: a
        # TensorDictSequential selecting them cost more than the network (64 games).
        body = TensorDictModule(
            _FirstOutputs(nn.Sequential(network.obs_normalizer, network.policy), len(kept)),
            in_keys=[observation],
            out_keys=kept,
        )
        actor = _gaussian_actor(group, body)
    value = None
    if with_value:
        value = ValueOperator(
            nn.Sequential(network.obs_normalizer, network.value),
            in_keys=[observation],
            out_keys=[(group, "state_value")],
        )
    return actor, value


def _lstm_modules(network: LstmPolicyNetwork, group: str, activations: bool, with_value: bool,
                  frozen: bool):
    observation = (group, "observation")
    encoder = TensorDictModule(
        nn.Sequential(network.obs_normalizer, network.policy_encoder),
        in_keys=[observation], out_keys=[(group, "activations")],
    )
    lstm = _lstm_module(network.policy_lstm, group, "activations", "lstm_h", "policy")
    head = TensorDictModule(network.policy_head, in_keys=[(group, "lstm_h")],
                            out_keys=_keys(group, "loc", "scale"))
    kept = [*_keys(group, "loc", "scale"), *lstm.out_keys[1:]]
    if activations:
        kept += _keys(group, "activations", "lstm_h")
    actor = _gaussian_actor(group, TensorDictSequential(encoder, lstm, head,
                                                        selected_out_keys=kept))
    if frozen:
        actor = LstmCollectionActor(network, actor, group, activations)
    value = None
    if with_value:
        value_encoder = TensorDictModule(
            nn.Sequential(network.obs_normalizer, network.value_encoder),
            in_keys=[observation], out_keys=[(group, "value_features")],
        )
        value_lstm = _lstm_module(network.value_lstm, group, "value_features", "value_lstm_h",
                                  "value")
        value_head = ValueOperator(network.value_head, in_keys=[(group, "value_lstm_h")],
                                   out_keys=[(group, "state_value")])
        value = TensorDictSequential(
            value_encoder, value_lstm, value_head,
            selected_out_keys=[(group, "state_value"), *value_lstm.out_keys[1:]],
        )
    return actor, value


def wrap_network(network: PolicyNetwork, game: str | None, group: str, *, name: str,
                 activations: bool = False, with_value: bool = False,
                 frozen: bool = False) -> AgentPolicy:
    """Wrap a policy network in TensorDict modules for ``group`` of ``game``.

    ``game=None`` wraps it for any environment with a ``(group, "observation")`` entry (the
    sizes are then the caller's business). ``frozen``: the policy only plays (no loss ever
    asks its actor for a distribution), so an MLP's actor is the fused
    :class:`GaussianCollectionActor`."""
    spec = check_group(game, group) if game is not None else None
    sizes = (spec.observation_dim_of(group), spec.act_dim) if spec is not None else None
    if sizes is not None and (network.obs_dim, network.act_dim) != sizes:
        raise ValueError(
            f"policy {name!r} has observation/action sizes {network.obs_dim}/{network.act_dim}, "
            f"but {group!r} of {game!r} needs {sizes[0]}/{sizes[1]}"
        )
    build = _mlp_modules if isinstance(network, MlpPolicyNetwork) else _lstm_modules
    actor, value = build(network, group, activations, with_value, frozen)
    return AgentPolicy(game=game, group=group, name=name, actor=actor, network=network,
                       value=value)


def _set_trainable(network: PolicyNetwork, trainable: bool) -> PolicyNetwork:
    network.requires_grad_(trainable)
    return network.train(trainable)


def load_zoo_network(game: str, name: str, group: str, *,
                     root: str | os.PathLike | None = None,
                     cache_dir: str | os.PathLike | None = None,
                     trainable: bool = False) -> PolicyNetwork:
    """The zoo network ``name`` playing ``group``: frozen and in eval mode unless ``trainable``."""
    entry = get_zoo_entry(game, name)
    flat = load_zoo_parameters(game, name, group, root=root, cache_dir=cache_dir)
    network = network_from_flat(entry.network, flat, entry.obs_dim, entry.act_dim)
    return _set_trainable(network, trainable)


def make_trainable_policy(game: str, group: str, *,
                          hidden_sizes: Sequence[int] = MLP_HIDDEN_SIZES,
                          activations: bool = False, with_value: bool = True,
                          device: torch.device | str | None = None,
                          name: str = "trainable") -> AgentPolicy:
    """A fresh, randomly initialised MLP policy for ``group`` (the adversary's class).

    Its observation normaliser starts empty: call ``policy.network.obs_normalizer.update(obs)``
    on the observations collected during training.
    """
    spec = check_group(game, group)
    network = MlpPolicyNetwork(spec.observation_dim_of(group), spec.act_dim,
                               hidden_sizes).to(device)
    return wrap_network(network, game, group, name=name, activations=activations,
                        with_value=with_value)


def make_trainable_policy_for(obs_dim: int, act_dim: int, group: str, *,
                              hidden_sizes: Sequence[int] = MLP_HIDDEN_SIZES,
                              with_value: bool = True, device: torch.device | str | None = None,
                              name: str = "trainable") -> AgentPolicy:
    """Like :func:`make_trainable_policy` for any environment, given its group's sizes."""
    network = MlpPolicyNetwork(obs_dim, act_dim, hidden_sizes).to(device)
    return wrap_network(network, None, group, name=name, with_value=with_value)


def role_mismatch(meta: dict, game: str, group: str) -> str | None:
    """Why a trained policy cannot play ``group`` of ``game``, from what its checkpoint's meta
    says it was trained as (``game``, ``group``); None if it can (or its meta does not say).
    Sizes alone do not tell: the two seats of a game have the same sizes."""
    trained_game, trained_group = meta.get("game"), meta.get("group")
    if trained_game is not None and trained_game != game:
        return f"it was trained for {trained_game}, not {game}"
    if trained_group is not None and trained_group != group and not seats_are_one_role(game):
        return f"it was trained as the {trained_group} of {game}, not as the {group}"
    return None


class SeatMismatchError(ValueError):
    """A trained policy asked to play a game or seat it was not trained for; the message lists
    ``players``, the names that can play that seat."""

    def __init__(self, name: str, game: str, group: str, mismatch: str, players: Sequence[str]):
        self.name, self.game, self.group, self.mismatch = name, game, group, mismatch
        super().__init__(f"{name} cannot play the {group} of {game}: {mismatch} (players of the "
                         f"{group}: {', '.join(players)}, or a policy trained as the {group})")


def _baseline_policy(game: str, name: str, group: str) -> AgentPolicy:
    spec = check_group(game, group)
    if name == "Rand":
        module = UniformRandomAction(spec.act_dim, spec.action_bound)
    else:
        module = ZeroAction(spec.act_dim)
    actor = TensorDictModule(module, in_keys=[(group, "observation")],
                             out_keys=[(group, "action")])
    return AgentPolicy(game=game, group=group, name=name, actor=actor)


def _saved_torchrl_policy(path: str, game: str, group: str, architecture, activations: bool,
                          learns: bool, device) -> AgentPolicy:
    from torchrl_adv.modules.torchrl_policy import load_torchrl_policy

    if learns:
        raise ValueError(f"{path} is a saved TorchRL actor: it plays frozen (no value branch, "
                         "no training); train from it with the project's checkpoints instead")
    policy = load_torchrl_policy(path, game, group, architecture, activations=activations)
    policy.actor.to(device)
    return policy


def make_policy(game: str, name_or_path: str | os.PathLike, group: str, *,
                root: str | os.PathLike | None = None,
                cache_dir: str | os.PathLike | None = None,
                activations: bool = False, with_value: bool = False, trainable: bool = False,
                device: torch.device | str | None = None, architecture=None) -> AgentPolicy:
    """The policy ``name_or_path`` playing ``group`` of ``game``.

    ``name_or_path`` is a zoo name of the game (see :func:`~torchrl_adv.modules.zoo.zoo_names`),
    ``"Rand"``, ``"Zero"`` or the path of a checkpoint saved by ``save_policy``, or, with
    ``architecture`` (``zoo.architecture``), of a TorchRL actor's saved state dict
    (:mod:`~torchrl_adv.modules.torchrl_policy`). ``root`` and ``cache_dir`` say where zoo
    files come from (see :mod:`torchrl_adv.modules.zoo`). Networks are frozen unless
    ``trainable`` (then an unfrozen copy, e.g. for fine-tuning a victim).
    """
    check_group(game, group)
    name = os.fspath(name_or_path)
    if name in BASELINE_NAMES:
        if with_value or trainable or activations:
            raise ValueError(f"the {name} baseline has no network: no value, training "
                             f"or activations")
        return _baseline_policy(game, name, group)
    if name in zoo_names(game):
        network = load_zoo_network(game, name, group, root=root, cache_dir=cache_dir,
                                   trainable=trainable)
    elif Path(name).is_file():
        try:
            network, meta = load_policy_checkpoint(name)
        except PolicyCheckpointError:
            if architecture is None:
                raise
            return _saved_torchrl_policy(name, game, group, architecture, activations,
                                         with_value or trainable, device)
        mismatch = role_mismatch(meta, game, group)
        if mismatch is not None:
            raise SeatMismatchError(name, game, group, mismatch,
                                    (*zoo_names(game, group), *BASELINE_NAMES))
        _set_trainable(network, trainable)
    else:
        raise ValueError(
            f"{name!r} is neither a policy of {game!r} for {group!r} (valid names: "
            f"{', '.join((*zoo_names(game, group), *BASELINE_NAMES))}) nor an existing "
            "checkpoint file"
        )
    return wrap_network(network.to(device), game, group, name=name, activations=activations,
                        with_value=with_value, frozen=not trainable)
