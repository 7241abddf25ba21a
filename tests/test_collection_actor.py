"""The fused actors that collectors act with (MLP learners, frozen MLP and LSTM players) give
exactly the outputs and random draws of the actors made of TorchRL modules, and always the
learner's current weights."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from torchrl_adv.envs import roles
from torchrl_adv.modules.policies import (
    GaussianCollectionActor,
    LstmCollectionActor,
    load_zoo_network,
    wrap_network,
)
from torchrl_adv.pipelines import attack
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import resolve_player

GAME = "you_shall_not_pass"


def _act(actor, td: TensorDict, seed: int, mode) -> tuple[TensorDict, torch.Tensor]:
    """The actor's outputs from ``seed``, and the generator's next draw after it."""
    torch.manual_seed(seed)
    with torch.no_grad(), set_exploration_type(mode):
        out = actor(td.clone())
    return out, torch.rand(4)


@pytest.mark.parametrize("activations", [False, True])
@pytest.mark.parametrize("batch", [(64,), (3, 5), ()])
def test_fused_actor_matches_the_probabilistic_actor_bit_for_bit(zoo, batch, activations):
    victim_group, _ = roles(GAME)
    network = load_zoo_network(GAME, "ZooV1", victim_group, root=zoo["root"])
    loss_ready = wrap_network(network, GAME, victim_group, name="ZooV1", activations=activations)
    fused = wrap_network(network, GAME, victim_group, name="ZooV1", activations=activations,
                         frozen=True)
    assert isinstance(fused.actor, GaussianCollectionActor)
    assert loss_ready.collection_actor().out_keys == fused.actor.out_keys
    td = TensorDict({(victim_group, "observation"): torch.randn(*batch, network.obs_dim)},
                    batch)
    for mode in (ExplorationType.RANDOM, ExplorationType.DETERMINISTIC):
        expected, expected_next = _act(loss_ready.actor, td, 7, mode)
        actual, actual_next = _act(fused.actor, td, 7, mode)
        assert set(actual.keys(True, True)) == set(expected.keys(True, True))
        for key in expected.keys(True, True):
            assert torch.equal(actual[key], expected[key]), (mode, key)
        assert torch.equal(actual_next, expected_next)  # the same draws were taken


@pytest.mark.parametrize("activations", [False, True])
@pytest.mark.parametrize("batch", [(16,), (3, 2), ()])
def test_fused_lstm_actor_matches_the_torchrl_modules_over_steps_with_resets(zoo, batch,
                                                                           activations):
    game, name = "kick_and_defend", "ZooV1"
    group, _ = roles(game)
    network = load_zoo_network(game, name, group, root=zoo["root"])
    modules = wrap_network(network, game, group, name=name, activations=activations)
    fused = wrap_network(network, game, group, name=name, activations=activations, frozen=True)
    assert isinstance(fused.actor, LstmCollectionActor) and fused.is_recurrent
    generator = torch.Generator().manual_seed(0)
    td = TensorDict({"is_init": torch.ones(*batch, 1, dtype=torch.bool)}, batch)
    for step in range(6):  # the state carried from step to step, some games restarting
        td[group, "observation"] = torch.randn(*batch, network.obs_dim, generator=generator)
        expected, expected_next = _act(modules.actor, td, step, ExplorationType.RANDOM)
        actual, actual_next = _act(fused.actor, td, step, ExplorationType.RANDOM)
        assert set(actual.keys(True, True)) == set(expected.keys(True, True))
        for key in expected.keys(True, True):
            assert torch.equal(actual[key], expected[key]), (step, key)
        assert torch.equal(actual_next, expected_next)
        td = TensorDict({"is_init": torch.rand(*batch, 1, generator=generator) < 0.3,
                         group: expected["next", group].to_dict()}, batch)
    sequence = TensorDict({(group, "observation"): torch.randn(4, 5, network.obs_dim),
                           "is_init": torch.rand(4, 5, 1) < 0.3}, [4, 5])
    with torch.no_grad(), set_recurrent_mode(True):  # whole sequences: TorchRL's modules
        whole = fused.actor(sequence.clone())
        expected = modules.actor(sequence.clone())
    assert torch.equal(whole[group, "loc"], expected[group, "loc"])


def test_collection_actor_acts_with_the_learners_current_weights():
    _, adversary_group = roles(GAME)
    adversary = attack.make_adversary(GAME, adversary_group)
    collection = adversary.collection_actor()
    obs = torch.randn(8, adversary.network.obs_dim) * 3
    td = TensorDict({(adversary_group, "observation"): obs}, [8])
    with torch.no_grad():  # a learning step and a normaliser update, in place
        adversary.network.policy.head.linear.weight.add_(0.1)
        adversary.network.policy.head.logstd.sub_(0.5)
    adversary.network.obs_normalizer.update(obs)
    expected, _ = _act(adversary.actor, td, 3, ExplorationType.RANDOM)
    actual, _ = _act(collection, td, 3, ExplorationType.RANDOM)
    for key in ("loc", "scale", "action", "action_log_prob"):
        assert torch.equal(actual[adversary_group, key], expected[adversary_group, key]), key


@pytest.mark.parametrize("game,fused_class", [(GAME, GaussianCollectionActor),
                                              ("kick_and_defend", LstmCollectionActor)])
def test_collected_batch_is_bit_identical_with_fused_actors(zoo, game, fused_class):
    """Both players acting through TorchRL's collector for 40 steps of 6 games (episodes end
    and reset in the batch): the fused actors give the same batch as the TorchRL modules."""
    victim_group, adversary_group = roles(game)
    victim = resolve_player(game, "ZooV1", victim_group, zoo=zoo)
    network = victim.policy.network
    modules_victim = wrap_network(network, game, victim_group, name="ZooV1")
    torch.manual_seed(0)
    adversary = attack.make_adversary(game, adversary_group)

    def collect(policy):
        env = matches.make_match_env(game, {victim_group: victim}, num_envs=6,
                                     reward_group=adversary_group, seed=0,
                                     episode_limit=25)
        collector = matches.match_collector(env, policy, steps_per_batch=40)
        torch.manual_seed(1)
        batch = next(iter(collector))
        collector.shutdown()
        return batch

    expected = collect(TensorDictSequential(modules_victim.actor, adversary.actor))
    actual = collect(TensorDictSequential(victim.policy.actor, adversary.collection_actor()))
    assert isinstance(victim.policy.actor, fused_class)
    assert expected["next", "done"].any()
    assert set(actual.keys(True, True)) == set(expected.keys(True, True))
    for key in expected.keys(True, True):
        assert torch.equal(actual[key], expected[key]), key
