"""The fused Gaussian actor that collectors act with gives exactly the ProbabilisticActor's
outputs and random draws, and always the learner's current weights."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_adv.envs import roles
from torchrl_adv.modules.policies import GaussianCollectionActor, load_zoo_network, wrap_network
from torchrl_adv.pipelines import attack, matches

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


def test_collected_batch_is_bit_identical_with_fused_actors(zoo):
    """Both players acting through TorchRL's collector for 40 steps of 6 games (episodes end
    and reset in the batch): the fused actors give the same batch as the ProbabilisticActors."""
    victim_group, adversary_group = roles(GAME)
    victim = matches.resolve_player(GAME, "ZooV1", victim_group, zoo=zoo)
    network = victim.policy.network
    loss_ready_victim = wrap_network(network, GAME, victim_group, name="ZooV1")
    torch.manual_seed(0)
    adversary = attack.make_adversary(GAME, adversary_group)

    def collect(policy):
        env = matches.make_match_env(GAME, {victim_group: victim}, num_envs=6,
                                     reward_group=adversary_group, seed=0,
                                     episode_limit=25)
        collector = matches.match_collector(env, policy, steps_per_batch=40)
        torch.manual_seed(1)
        batch = next(iter(collector))
        collector.shutdown()
        return batch

    expected = collect(TensorDictSequential(loss_ready_victim.actor, adversary.actor))
    actual = collect(TensorDictSequential(victim.policy.actor, adversary.collection_actor()))
    assert isinstance(victim.policy.actor, GaussianCollectionActor)
    assert expected["next", "done"].any()
    assert set(actual.keys(True, True)) == set(expected.keys(True, True))
    for key in expected.keys(True, True):
        assert torch.equal(actual[key], expected[key]), key
