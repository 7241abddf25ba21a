"""Reward shaping of the attack: the victim's own value as a potential (MLP and LSTM victims,
terminated and truncated steps, collector batch boundaries), the victim left untouched by
training with it, and the dense game reward annealed away."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_adv.envs import make_env
from torchrl_adv.modules import make_policy
from torchrl_adv.pipelines import attack
from torchrl_adv.pipelines.playing.players import resolve_player
from torchrl_adv.pipelines.training.shaping import (
    RewardShaper,
    ShapingConfig,
    dense_anneal_weight,
    shape_rewards,
    shaping_key,
    victim_collection_module,
)

GAMMA = 0.99
# game, victim, victim group, adversary group: an MLP and an LSTM victim.
MLP_VICTIM = ("you_shall_not_pass", "ZooV1", "runner", "blocker")
LSTM_VICTIM = ("kick_and_defend", "ZooV1", "kicker", "keeper")
VICTIM_VALUE = ShapingConfig(kinds=("victim_value",))


def reference_values(victim, observations: torch.Tensor) -> torch.Tensor:
    """The victim's normalised value (its value head before the return filter) along one
    unbroken episode ``observations`` ``[T, obs]``, from its network's layers directly."""
    network = victim.network
    normalized = network.obs_normalizer(observations)
    with torch.no_grad():
        if victim.is_recurrent:
            features, _ = network.value_lstm(network.value_encoder(normalized)[None])
            return network.value_head.linear(features[0])
        features, _ = network.value.trunk(normalized)
        return network.value.head.linear(features)


def reference_shaping(values: torch.Tensor, terminated: bool) -> torch.Tensor:
    """gamma Phi(s') - Phi(s), Phi = -V, Phi = 0 after a terminated last step, along one
    episode's values ``[T + 1, 1]``."""
    potential = -values
    next_potential = potential[1:].clone()
    if terminated:
        next_potential[-1] = 0.0
    return GAMMA * next_potential - potential[:-1]


def value_states(victim, observations: torch.Tensor):
    """The value LSTM's (h, c) before each of ``observations`` ``[T, obs]``, from a zero state:
    ``[T + 1, 1, 128]`` each (the last one after every observation)."""
    network = victim.network
    features = network.value_encoder(network.obs_normalizer(observations))
    states = [torch.zeros(1, network.value_lstm.hidden_size)] * 2
    hidden, cell = [states[0]], [states[1]]
    with torch.no_grad():
        for t in range(len(observations)):
            _, (h, c) = network.value_lstm(features[t:t + 1][None], (hidden[-1][None],
                                                                       cell[-1][None]))
            hidden.append(h[0])
            cell.append(c[0])
    return torch.stack(hidden), torch.stack(cell)


@pytest.fixture(scope="module")
def episode_observations():
    """Three consecutive observations s0, s1, s2 of each victim, from a real rollout."""
    observations = {}
    for game, _, group, _ in (MLP_VICTIM, LSTM_VICTIM):
        rollout = make_env(game, num_envs=1, seed=0).rollout(2, break_when_any_done=False)
        observations[game] = torch.cat([rollout[0, :1][group, "observation"],
                                        rollout["next", group, "observation"][0]])
    return observations


def two_step_batch(victim, adversary_group: str, observations: torch.Tensor, end: str):
    """A hand-built batch ``[1, 2]``: s0 -> s1 -> s2, the second step running on, terminated or
    truncated; the sparse reward is 0 and an LSTM victim's value states are the true ones."""
    group = victim.group
    terminated = torch.tensor([[False], [end == "terminated"]])
    truncated = torch.tensor([[False], [end == "truncated"]])
    flags = {"terminated": terminated, "truncated": truncated, "done": terminated | truncated}
    data = TensorDict({
        group: {"observation": observations[:2]},
        "is_init": torch.tensor([[True], [False]]),
        "next": {group: {"observation": observations[1:]},
                 adversary_group: {"reward": torch.zeros(2, 1), **flags}},
    }, batch_size=[2])
    if victim.is_recurrent:
        hidden, cell = value_states(victim, observations[:2])
        data[group, "value_h"], data[group, "value_c"] = hidden[:2], cell[:2]
        data["next", group, "value_h"], data["next", group, "value_c"] = hidden[1:], cell[1:]
    return data.unsqueeze(0)


@pytest.mark.parametrize("end", ["running", "terminated", "truncated"])
@pytest.mark.parametrize("victim_spec", [MLP_VICTIM, LSTM_VICTIM], ids=["mlp", "lstm"])
def test_shaping_is_the_change_of_the_victims_value_potential(victim_spec, end, zoo,
                                                              episode_observations):
    game, name, group, adversary_group = victim_spec
    victim = make_policy(game, name, group, with_value=True, **zoo)
    observations = episode_observations[game]
    # The two steps, then a new episode in the same batch (the same two steps, running on).
    data = torch.cat([two_step_batch(victim, adversary_group, observations, end),
                      two_step_batch(victim, adversary_group, observations, "running")], dim=1)

    shape_rewards(data, VICTIM_VALUE, adversary_group=adversary_group, gamma=GAMMA, frames=0,
                  victim=victim)

    values = reference_values(victim, observations)  # V(s0), V(s1), V(s2)
    expected = reference_shaping(values, terminated=end == "terminated")
    reward = data["next", adversary_group, "reward"][0]
    torch.testing.assert_close(reward[:2], expected, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(reward[2:], reference_shaping(values, terminated=False),
                               rtol=1e-5, atol=1e-5)
    assert torch.equal(data[shaping_key(adversary_group, "victim_value")][0], reward)
    if end == "terminated":  # Phi(terminal) = 0: the last step pays V(s1) back
        torch.testing.assert_close(reward[1], values[1], rtol=1e-5, atol=1e-5)


def test_raw_value_scale_uses_the_denormalised_value(zoo, episode_observations):
    game, name, group, adversary_group = MLP_VICTIM
    victim = make_policy(game, name, group, with_value=True, **zoo)
    observations = episode_observations[game]
    data = two_step_batch(victim, adversary_group, observations, "running")
    raw = ShapingConfig(kinds=("victim_value",), shaping_coef=0.01, shaping_value="raw")

    shape_rewards(data, raw, adversary_group=adversary_group, gamma=GAMMA, frames=0,
                  victim=victim)

    with torch.no_grad():
        values = victim.network.value(victim.network.obs_normalizer(observations))
    torch.testing.assert_close(data["next", adversary_group, "reward"][0],
                               0.01 * reference_shaping(values, terminated=False))


def test_lstm_value_state_across_batch_boundaries_is_one_unbroken_pass(zoo):
    game, name, group, adversary_group = LSTM_VICTIM
    victim = resolve_player(game, name, group, zoo=zoo, with_value=True)
    # Episodes of 6 steps, batches of 4: the first episode spans the boundary, the second
    # starts inside the second batch.
    env = attack.make_attack_env(game, victim, adversary_group, num_envs=2, seed=0,
                                 game_kwargs={"episode_limit": 6})
    adversary = attack.make_adversary(env, adversary_group)
    policy = TensorDictSequential(victim_collection_module(victim.policy), adversary.actor)
    collector = Collector(env, policy, frames_per_batch=8, total_frames=16)
    batches = [shape_rewards(batch, VICTIM_VALUE, adversary_group=adversary_group,
                             gamma=GAMMA, frames=0, victim=victim.policy)
               for batch in collector]
    collector.shutdown()
    data = torch.cat(batches, dim=-1)  # [2 games, 8 steps]
    assert data["next", "terminated"][:, 5].all() and data["is_init"][:, 6].all()

    for game_data in data:
        starts = [0, 6]
        for start, stop in zip(starts, [*starts[1:], 8]):
            episode = game_data[start:stop]
            assert episode["is_init"][0] and not episode["is_init"][1:].any()
            observations = torch.cat([episode[group, "observation"],
                                      episode["next", group, "observation"][-1:]])
            values = reference_values(victim.policy, observations)
            expected = reference_shaping(values, bool(episode["next", "terminated"][-1]))
            term = episode[shaping_key(adversary_group, "victim_value")]
            torch.testing.assert_close(term, expected, rtol=1e-5, atol=1e-5)
            # Added to the sparse outcome: +-1 at the end of the episode, 0 before.
            outcome = episode["next", adversary_group, "reward"] - term
            assert torch.equal(outcome.abs(), episode["next", "done"].float())


def test_victim_is_bit_identical_after_training_with_shaping(zoo):
    game, name, group, adversary_group = LSTM_VICTIM
    victim = resolve_player(game, name, group, zoo=zoo, with_value=True)
    before = {k: v.clone() for k, v in victim.policy.network.state_dict().items()}
    env = attack.make_attack_env(game, victim, adversary_group, num_envs=4, seed=0)
    adversary = attack.make_adversary(env, adversary_group)
    keys = dict(action=(adversary_group, "action"),
                sample_log_prob=(adversary_group, "action_log_prob"),
                value=(adversary_group, "state_value"), reward=(adversary_group, "reward"),
                done=(adversary_group, "done"), terminated=(adversary_group, "terminated"),
                advantage=(adversary_group, "advantage"),
                value_target=(adversary_group, "value_target"))
    loss_module = ClipPPOLoss(adversary.actor, adversary.value)
    loss_module.set_keys(**keys)
    gae = GAE(gamma=GAMMA, lmbda=0.95, value_network=adversary.value)
    gae.set_keys(**{k: keys[k] for k in ("value", "reward", "done", "terminated", "advantage",
                                          "value_target")})
    policy = TensorDictSequential(victim_collection_module(victim.policy), adversary.actor)
    # Every parameter of the collector's policy, the victim's included, is offered to Adam.
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-2)
    collector = Collector(env, policy, frames_per_batch=32, total_frames=64)
    shaper = RewardShaper(ShapingConfig(kinds=("victim_value", "dense_anneal")),
                          adversary_group, GAMMA, victim.policy)
    frames = 0
    for data in collector:
        data = shaper(data, frames)
        assert not data["next", adversary_group, "reward"].requires_grad
        with torch.no_grad():
            gae(data)
        for _ in range(3):
            losses = loss_module(data.reshape(-1))
            optimizer.zero_grad()
            (losses["loss_objective"] + losses["loss_critic"]).backward()
            optimizer.step()
        frames += data.numel()
    collector.shutdown()

    assert set(shaper.summary(data)) == {"shaping_victim_value", "shaping_dense_anneal"}
    for k, v in victim.policy.network.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert all(p.grad is None for p in victim.policy.network.parameters())


def test_dense_reward_is_annealed_linearly_from_one_to_zero():
    anneal = ShapingConfig(kinds=("dense_anneal",), dense_anneal_frames=1000, dense_scale=10.0)
    assert [dense_anneal_weight(f, 1000) for f in (0, 250, 500, 1000, 1500)] == [
        1.0, 0.75, 0.5, 0.0, 0.0]
    outcome = torch.tensor([[[0.0], [0.0], [1.0]]])
    dense = torch.tensor([[[3.0], [-2.0], [5.0]]])
    for frames, alpha in ((0, 1.0), (250, 0.75), (2000, 0.0)):
        data = TensorDict({"next": {"blocker": {"reward": outcome.clone(),
                                                "dense_reward": dense}}}, batch_size=[1, 3])
        shape_rewards(data, anneal, adversary_group="blocker", gamma=GAMMA, frames=frames)
        torch.testing.assert_close(data["next", "blocker", "reward"],
                                   outcome + alpha * dense / 10.0)


def test_shaping_config_from_the_attack_config():
    assert ShapingConfig.from_config({}).kinds == ()
    config = ShapingConfig.from_config({"shaping": "victim_value", "shaping_coef": 0.5})
    assert config.kinds == ("victim_value",) and config.shaping_coef == 0.5
    assert config.uses_victim_value
    config = ShapingConfig.from_config({"shaping": ["victim_value", "dense_anneal"],
                                        "dense_anneal_frames": 2_000_000, "dense_scale": 100})
    assert config.kinds == ("victim_value", "dense_anneal")
    assert (config.dense_anneal_frames, config.dense_scale) == (2_000_000, 100.0)
    with pytest.raises(ValueError, match="attack.shaping must be one of victim_value"):
        ShapingConfig.from_config({"shaping": "curiosity"})
    with pytest.raises(ValueError, match=r"attack.dense_scale must be a number > 0, got 0"):
        ShapingConfig(kinds="dense_anneal", dense_scale=0)


def test_victim_value_shaping_needs_the_collected_value_state(zoo, episode_observations):
    game, name, group, adversary_group = LSTM_VICTIM
    victim = make_policy(game, name, group, with_value=True, **zoo)
    data = two_step_batch(victim, adversary_group, episode_observations[game], "running")
    del data[group, "value_h"]
    with pytest.raises(KeyError, match="victim_collection_module"):
        shape_rewards(data, VICTIM_VALUE, adversary_group=adversary_group, gamma=GAMMA,
                      frames=0, victim=victim)
    without_value = make_policy(game, name, group, **zoo)
    with pytest.raises(ValueError, match="with_value=True"):
        victim_collection_module(without_value)
    with pytest.raises(ValueError, match="with_value=True"):
        RewardShaper(VICTIM_VALUE, adversary_group, GAMMA, without_value)
