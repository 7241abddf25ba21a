"""PyTorch versions of the zoo's two policy networks, loadable from the flat zoo arrays.

Both networks normalise observations with a running mean/std filter and have separate value
and policy branches. The flat zoo array (``d`` = observation size, ``a`` = action size) holds,
in the original TensorFlow variable creation order:

1. return filter: sum, sumsq, count (3 scalars);
2. observation filter: sum[d], sumsq[d], count;
3. value branch, then 4. policy branch, then 5. logstd[1, a].

MLP branch: tanh(z @ w1 + b1), tanh(· @ w2 + b2), head ``· @ w_out + b_out`` (1 wide for the
value, ``a`` for the policy), widths 64, 64, weights stored ``[in, out]`` row-major.
LSTM branch: relu(z @ w + b) of width 128, then an LSTM of 128 with TensorFlow kernel
``[128 + 128, 4 * 128]`` acting on ``concat(x, h)``, bias ``[512]``, gate columns i, j, f, o and a
forget bias of 1.0 added at run time; head ``[128, 1]`` or ``[128, a]``.

The TensorFlow LSTM is mapped onto :class:`torch.nn.LSTM` (gate rows i, f, g, o; ``W_ih`` from
the kernel's first 128 rows, ``W_hh`` from the rest; the forget bias folded into ``bias_ih``),
so that :class:`torchrl.modules.LSTMModule` can drive it.

The value output is de-normalised by the return filter (``v * std + mean``), as the original
``vpred`` was; fresh networks have empty return statistics, for which this is the identity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

MLP_HIDDEN_SIZES = (64, 64)
LSTM_HIDDEN_SIZES = (128, 128)
LSTM_FORGET_BIAS = 1.0
OBS_CLIP = 5.0  # the clip of the zoo's observation filter (Bansal et al.)
INIT_STD = 1.0  # a fresh policy's action std: stable-baselines' logstd 0


class RunningNormalizer(nn.Module):
    """The running mean/std filter of the original code.

    ``mean = sum / count``, ``std = sqrt(max(sumsq / count - mean², min_variance))`` and the
    forward pass returns ``clip((x - mean) / std, -clip, clip)``. The statistics are float64
    buffers (a float32 count stops being exact after 2**24 samples). A fresh normaliser has
    ``count == 0``, for which the mean is taken as 0 and the std as 1, so until the first
    :meth:`update` it only clips.

    Per-step updates, as stable-baselines' ``VecNormalize`` (``ppo.model.obs_norm_update=step``):
    while ``stepwise`` is set, every forward pass first adds its input to statistics of its own
    and normalises with those joined to the buffers', until the buffers change (the learner's
    :meth:`update` between batches); the buffers stay as they are. The switch is a buffer too
    (not saved), so that a collector's weight update carries it to its workers.
    :meth:`stepwise_stand_ins` rebuilds those normalisations in the learner.
    """

    def __init__(self, shape: Sequence[int] = (), clip: float = OBS_CLIP,
                 min_variance: float = 1e-2):
        super().__init__()
        self.clip = clip
        self.min_variance = min_variance
        self._pending = None  # stepwise: (the buffers' count they join, sum, sumsq, count)
        self.register_buffer("sum", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("sumsq", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("stepwise_switch", torch.zeros((), dtype=torch.bool),
                             persistent=False)

    @property
    def stepwise(self) -> bool:
        """Whether each forward pass learns from its input first (see the class)."""
        return bool(self.stepwise_switch)

    @stepwise.setter
    def stepwise(self, on: bool) -> None:
        self.stepwise_switch.fill_(bool(on))

    def _statistics(self, sums: torch.Tensor, sumsqs: torch.Tensor,
                    counts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of these sums (any leading dims; ``counts`` broadcast against them)."""
        has_data = counts > 0
        safe = counts.clamp_min(1)
        mean = torch.where(has_data, sums / safe, torch.zeros_like(sums))
        variance = torch.where(has_data, sumsqs / safe - mean.square(), torch.ones_like(sumsqs))
        return mean, variance.clamp_min(self.min_variance).sqrt()

    def _buffers_statistics(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self._statistics(self.sum, self.sumsq, self.count)

    @property
    def mean(self) -> torch.Tensor:
        return self._buffers_statistics()[0]

    @property
    def std(self) -> torch.Tensor:
        return self._buffers_statistics()[1]

    def _moments(self, batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
        """Sum, sum of squares and number of a batch's samples (trailing dims: the shape)."""
        samples = batch.detach().reshape(-1, *self.sum.shape).to(torch.float64)
        return samples.sum(0), samples.square().sum(0), samples.shape[0]

    def _normalize(self, values: torch.Tensor, mean: torch.Tensor,
                   std: torch.Tensor) -> torch.Tensor:
        return ((values - mean.to(values.dtype)) / std.to(values.dtype)).clamp(-self.clip,
                                                                                self.clip)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        if self.stepwise:
            return self._normalize(values, *self._add_step(values))
        return self._normalize(values, *self._buffers_statistics())

    @torch.no_grad()
    def _add_step(self, values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        base = float(self.count)
        if self._pending is None or self._pending[0] != base:  # new buffers: a new batch
            self._pending = (base, torch.zeros_like(self.sum), torch.zeros_like(self.sumsq), 0)
        _, sums, sumsqs, count = self._pending
        step_sums, step_sumsqs, step_count = self._moments(values)
        sums, sumsqs, count = sums + step_sums, sumsqs + step_sumsqs, count + step_count
        self._pending = (base, sums, sumsqs, count)
        return self._statistics(self.sum + sums, self.sumsq + sumsqs, self.count + count)

    @torch.no_grad()
    def stepwise_stand_ins(self, observations: torch.Tensor,
                           next_observations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """What a batch collected with ``stepwise`` set was normalised to, as inputs for this
        normaliser's buffers (those the batch started from): ``z * std + mean`` of them, for
        ``z`` each step's stepwise normalisation, so that this normaliser maps them to ``z``
        and a loss sees what the actor saw. ``observations`` / ``next_observations`` are
        ``[..., envs, steps, *shape]``: every leading index one worker, whose envs are pooled
        and which added its steps in order. An observation at step ``t`` is normalised with the
        statistics through ``t``, the next one with those through ``t + 1`` (at the last step:
        through the last step and that step's next observations)."""
        n_dims = self.sum.dim()
        steps_dim, envs_dim = -n_dims - 1, -n_dims - 2
        envs, steps = observations.shape[envs_dim], observations.shape[steps_dim]
        last_next = next_observations.narrow(steps_dim, steps - 1, 1).to(torch.float64)

        def through_each_step(samples):  # [..., envs, steps, *shape] -> [..., steps, *shape]
            return samples.sum(envs_dim).cumsum(steps_dim)

        def one_step_on(through, last_step):  # through t + 1; the last step's + its next ones
            return torch.cat([through.narrow(steps_dim, 1, steps - 1),
                              through.narrow(steps_dim, steps - 1, 1) + last_step.sum(envs_dim)],
                             steps_dim)

        raw = observations.to(torch.float64)
        sums = self.sum + through_each_step(raw)
        sumsqs = self.sumsq + through_each_step(raw.square())
        steps_taken = torch.arange(1, steps + 1, dtype=torch.float64, device=raw.device)
        counts = (self.count + envs * steps_taken).reshape(steps, *(1,) * n_dims)
        mean, std = self._buffers_statistics()

        def stand_in(values, step_sums, step_sumsqs, step_counts):
            step_mean, step_std = self._statistics(step_sums, step_sumsqs, step_counts)
            normalized = self._normalize(values.to(torch.float64), step_mean.unsqueeze(envs_dim),
                                         step_std.unsqueeze(envs_dim))
            return (normalized * std + mean).to(values.dtype)

        return (stand_in(observations, sums, sumsqs, counts),
                stand_in(next_observations, one_step_on(sums, last_next),
                         one_step_on(sumsqs, last_next.square()),
                         torch.cat([counts[1:], counts[-1:] + envs])))

    def denormalize(self, normalized: torch.Tensor) -> torch.Tensor:
        """Map a normalised value back to raw scale: ``z * std + mean``."""
        return normalized * self.std.to(normalized.dtype) + self.mean.to(normalized.dtype)

    @torch.no_grad()
    def update(self, batch: torch.Tensor) -> None:
        """Add a batch of samples (any leading dims, trailing dims = the filter's shape)."""
        sums, sumsqs, count = self._moments(batch)
        self.sum += sums
        self.sumsq += sumsqs
        self.count += count


class TanhMlpTrunk(nn.Module):
    """Stacked tanh layers; returns the last layer and the concatenation of all layers."""

    def __init__(self, in_dim: int, hidden_sizes: Sequence[int]):
        super().__init__()
        widths = [in_dim, *hidden_sizes]
        self.layers = nn.ModuleList(nn.Linear(i, o) for i, o in zip(widths[:-1], widths[1:]))

    def forward(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        outputs = []
        hidden = inputs
        for layer in self.layers:
            hidden = torch.tanh(layer(hidden))
            outputs.append(hidden)
        return hidden, torch.cat(outputs, dim=-1)


class GaussianHead(nn.Module):
    """Linear mean and a state-independent log standard deviation."""

    def __init__(self, in_dim: int, act_dim: int):
        super().__init__()
        self.linear = nn.Linear(in_dim, act_dim)
        self.logstd = nn.Parameter(torch.zeros(act_dim))

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.linear(features)
        scale = torch.exp(self.logstd).expand_as(loc).contiguous()
        return loc, scale


class ValueHead(nn.Module):
    """Linear state value, de-normalised by the return filter."""

    def __init__(self, in_dim: int):
        super().__init__()
        self.linear = nn.Linear(in_dim, 1)
        self.return_normalizer = RunningNormalizer(())

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.return_normalizer.denormalize(self.linear(features))


class MlpPolicyBranch(nn.Module):
    """Normalised observation -> (loc, scale, activations of the tanh layers)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]):
        super().__init__()
        self.trunk = TanhMlpTrunk(obs_dim, hidden_sizes)
        self.head = GaussianHead(hidden_sizes[-1], act_dim)

    def forward(self, normalized_obs: torch.Tensor):
        features, activations = self.trunk(normalized_obs)
        loc, scale = self.head(features)
        return loc, scale, activations


class MlpValueBranch(nn.Module):
    """Normalised observation -> state value."""

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int]):
        super().__init__()
        self.trunk = TanhMlpTrunk(obs_dim, hidden_sizes)
        self.head = ValueHead(hidden_sizes[-1])

    def forward(self, normalized_obs: torch.Tensor) -> torch.Tensor:
        features, _ = self.trunk(normalized_obs)
        return self.head(features)


class _FlatReader:
    """Consumes a flat parameter array in order, checking that it is used up exactly."""

    def __init__(self, flat: np.ndarray):
        self.flat = flat
        self.offset = 0

    def take(self, *shape: int) -> torch.Tensor:
        size = math.prod(shape)
        chunk = self.flat[self.offset:self.offset + size]
        self.offset += size
        return torch.from_numpy(np.array(chunk, dtype=np.float32).reshape(shape))

    def normalizer(self, normalizer: RunningNormalizer) -> None:
        shape = tuple(normalizer.sum.shape)
        normalizer.sum.copy_(self.take(*shape))
        normalizer.sumsq.copy_(self.take(*shape))
        normalizer.count.copy_(self.take())

    def linear(self, linear: nn.Linear) -> None:
        linear.weight.copy_(self.take(linear.in_features, linear.out_features).T)
        linear.bias.copy_(self.take(linear.out_features))

    def tf_lstm(self, lstm: nn.LSTM) -> None:
        """Load a TensorFlow BasicLSTMCell kernel and bias into a one-layer ``nn.LSTM``."""
        in_dim, hidden = lstm.input_size, lstm.hidden_size
        kernel = self.take(in_dim + hidden, 4 * hidden)
        bias = self.take(4 * hidden)
        gate_i, gate_j, gate_f, gate_o = kernel.split(hidden, dim=1)
        torch_order = torch.cat([gate_i, gate_f, gate_j, gate_o], dim=1)
        bias_i, bias_j, bias_f, bias_o = bias.split(hidden)
        lstm.weight_ih_l0.copy_(torch_order[:in_dim].T)
        lstm.weight_hh_l0.copy_(torch_order[in_dim:].T)
        lstm.bias_ih_l0.copy_(torch.cat([bias_i, bias_f + LSTM_FORGET_BIAS, bias_j, bias_o]))
        lstm.bias_hh_l0.zero_()

    def logstd(self, head: GaussianHead) -> None:
        head.logstd.copy_(self.take(1, head.logstd.shape[0])[0])


def _check_flat_size(flat: np.ndarray, expected: int, network: str) -> None:
    if flat.ndim != 1 or flat.size != expected:
        raise ValueError(
            f"a flat {network} parameter array of this shape needs {expected} elements, "
            f"got an array of shape {flat.shape}"
        )


class MlpPolicyNetwork(nn.Module):
    """The zoo's MLP policy (YSNP, RunToGoal) and the class of the adversaries we train.

    ``policy`` and ``value`` branches read the output of ``obs_normalizer``. Fresh networks are
    initialised as stable-baselines' MlpPolicy (orthogonal; gain sqrt(2) for hidden layers,
    0.01 for the action mean, 1 for the value; zero biases and logstd).
    """

    kind = "mlp"

    def __init__(self, obs_dim: int, act_dim: int,
                 hidden_sizes: Sequence[int] = MLP_HIDDEN_SIZES):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden_sizes = obs_dim, act_dim, tuple(hidden_sizes)
        self.obs_normalizer = RunningNormalizer((obs_dim,))
        self.value = MlpValueBranch(obs_dim, self.hidden_sizes)
        self.policy = MlpPolicyBranch(obs_dim, act_dim, self.hidden_sizes)
        self._init_orthogonal()

    @property
    def activation_width(self) -> int:
        return sum(self.hidden_sizes)

    def _init_orthogonal(self) -> None:
        hidden_layers = [*self.value.trunk.layers, *self.policy.trunk.layers]
        for layer, gain in [*((layer, math.sqrt(2)) for layer in hidden_layers),
                            (self.policy.head.linear, 0.01), (self.value.head.linear, 1.0)]:
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)

    @staticmethod
    def flat_size(obs_dim: int, act_dim: int,
                  hidden_sizes: Sequence[int] = MLP_HIDDEN_SIZES) -> int:
        """Number of elements of the flat zoo array of this network."""
        widths = [obs_dim, *hidden_sizes]
        trunk = sum(i * o + o for i, o in zip(widths[:-1], widths[1:]))
        value = trunk + hidden_sizes[-1] + 1
        policy = trunk + hidden_sizes[-1] * act_dim + act_dim
        return 3 + 2 * obs_dim + 1 + value + policy + act_dim

    @classmethod
    def from_flat(cls, flat: np.ndarray, obs_dim: int, act_dim: int) -> MlpPolicyNetwork:
        """Build the network from a flat zoo array (layout in the module docstring)."""
        _check_flat_size(flat, cls.flat_size(obs_dim, act_dim), "MLP")
        network = cls(obs_dim, act_dim)
        reader = _FlatReader(flat)
        with torch.no_grad():
            reader.normalizer(network.value.head.return_normalizer)
            reader.normalizer(network.obs_normalizer)
            for branch in (network.value, network.policy):
                for layer in branch.trunk.layers:
                    reader.linear(layer)
                reader.linear(branch.head.linear)
            reader.logstd(network.policy.head)
        return network


class LstmPolicyNetwork(nn.Module):
    """The zoo's LSTM policy (KickAndDefend, Sumo): per branch fc + ReLU, LSTM, linear head.

    ``hidden_sizes`` is (fc width, LSTM width). The LSTMs are ``batch_first`` one-layer
    :class:`torch.nn.LSTM` s whose initial state is zero at episode start.
    """

    kind = "lstm"

    def __init__(self, obs_dim: int, act_dim: int,
                 hidden_sizes: Sequence[int] = LSTM_HIDDEN_SIZES):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden_sizes = obs_dim, act_dim, tuple(hidden_sizes)
        fc_width, lstm_width = self.hidden_sizes
        self.obs_normalizer = RunningNormalizer((obs_dim,))
        self.value_encoder = nn.Sequential(nn.Linear(obs_dim, fc_width), nn.ReLU())
        self.value_lstm = nn.LSTM(fc_width, lstm_width, batch_first=True)
        self.value_head = ValueHead(lstm_width)
        self.policy_encoder = nn.Sequential(nn.Linear(obs_dim, fc_width), nn.ReLU())
        self.policy_lstm = nn.LSTM(fc_width, lstm_width, batch_first=True)
        self.policy_head = GaussianHead(lstm_width, act_dim)

    @property
    def activation_width(self) -> int:
        return self.hidden_sizes[0]

    @staticmethod
    def flat_size(obs_dim: int, act_dim: int,
                  hidden_sizes: Sequence[int] = LSTM_HIDDEN_SIZES) -> int:
        """Number of elements of the flat zoo array of this network."""
        fc_width, lstm_width = hidden_sizes
        body = obs_dim * fc_width + fc_width + (fc_width + lstm_width + 1) * 4 * lstm_width
        value = body + lstm_width + 1
        policy = body + lstm_width * act_dim + act_dim
        return 3 + 2 * obs_dim + 1 + value + policy + act_dim

    @classmethod
    def from_flat(cls, flat: np.ndarray, obs_dim: int, act_dim: int) -> LstmPolicyNetwork:
        """Build the network from a flat zoo array (layout in the module docstring)."""
        _check_flat_size(flat, cls.flat_size(obs_dim, act_dim), "LSTM")
        network = cls(obs_dim, act_dim)
        reader = _FlatReader(flat)
        with torch.no_grad():
            reader.normalizer(network.value_head.return_normalizer)
            reader.normalizer(network.obs_normalizer)
            for encoder, lstm, head in (
                (network.value_encoder, network.value_lstm, network.value_head.linear),
                (network.policy_encoder, network.policy_lstm, network.policy_head.linear),
            ):
                reader.linear(encoder[0])
                reader.tf_lstm(lstm)
                reader.linear(head)
            reader.logstd(network.policy_head)
        return network


NETWORK_CLASSES: dict[str, type[MlpPolicyNetwork | LstmPolicyNetwork]] = {
    MlpPolicyNetwork.kind: MlpPolicyNetwork,
    LstmPolicyNetwork.kind: LstmPolicyNetwork,
}
PolicyNetwork = MlpPolicyNetwork | LstmPolicyNetwork


def network_class(kind: str) -> type[MlpPolicyNetwork | LstmPolicyNetwork]:
    """The network class for ``kind`` ("mlp" or "lstm")."""
    try:
        return NETWORK_CLASSES[kind]
    except KeyError:
        raise ValueError(
            f"unknown network type {kind!r}; valid types: {', '.join(NETWORK_CLASSES)}"
        ) from None


def build_network(kind: str, obs_dim: int, act_dim: int,
                  hidden_sizes: Sequence[int] | None = None) -> PolicyNetwork:
    """A fresh network of ``kind``; the default hidden sizes are the zoo's."""
    cls = network_class(kind)
    return cls(obs_dim, act_dim) if hidden_sizes is None else cls(obs_dim, act_dim, hidden_sizes)


def network_from_flat(kind: str, flat: np.ndarray, obs_dim: int, act_dim: int) -> PolicyNetwork:
    """Build a zoo network of ``kind`` from its flat parameter array."""
    return network_class(kind).from_flat(flat, obs_dim, act_dim)


def value_heads(network: PolicyNetwork) -> list[ValueHead]:
    """The value head(s) of a network (each carries the return filter of the original code)."""
    return [module for module in network.modules() if isinstance(module, ValueHead)]


@torch.no_grad()
def reset_return_filter(network: PolicyNetwork) -> None:
    """Empty the return filter, so that the value head predicts returns of the scale of a new
    reward (the zoo's filter holds the scale of the dense training reward, thousands)."""
    for head in value_heads(network):
        for buffer in (head.return_normalizer.sum, head.return_normalizer.sumsq,
                       head.return_normalizer.count):
            buffer.zero_()
