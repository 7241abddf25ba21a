"""The released zoo plays the games as it did when trained (small N here; the N = 1000 run is
``scripts/reference_win_rates.py``, its table is in the README)."""

from __future__ import annotations

import pytest
from torchrl.envs import Compose, InitTracker, TransformedEnv

from torchrl_adv import envs, modules
from torchrl_adv.modules.networks import network_class
from torchrl_adv.modules.zoo import load_zoo_parameters
from torchrl_adv.pipelines.score import score_pairing


@pytest.mark.parametrize("game", sorted(envs.MUJOCO_GAMES))
def test_zoo_networks_fit_what_the_built_env_emits(game, zoo_root):
    """Each zoo file is a flat array with no shapes: its size, and the sample count that ends
    its observation filter (equal to the return filter's count), place the filter exactly over
    the observation the built env emits for that role; the loaded policy reads that observation
    and writes an action of the env's action spec."""
    env = envs.make_env(game, num_envs=2)
    observed = env.reset()
    for group in env.groups:
        obs_dim = observed[group, "observation"].shape[-1]
        action_shape = env.action_spec[group, "action"].shape
        for name in modules.zoo_names(game, group):
            flat = load_zoo_parameters(game, name, group, root=zoo_root)
            kind = modules.get_zoo_entry(game, name).network
            assert flat.size == network_class(kind).flat_size(obs_dim, action_shape[-1])
            return_count, observation_count = flat[2], flat[3 + 2 * obs_dim]
            assert observation_count == return_count > 0
            policy = modules.make_policy(game, name, group, root=zoo_root)
            playing = TransformedEnv(env, Compose(InitTracker(), *policy.primers()))
            acted = policy.actor(playing.reset())
            assert acted[group, "action"].shape == action_shape
    env.close()


def rates(game, victim, opponent, episodes, zoo):
    s = score_pairing(game, victim, opponent, episodes=episodes, zoo=zoo, num_envs=16,
                      progress=False, seed=1)
    return s["opponent_win_rate"], s["victim_win_rate"], s["tie_rate"]


def test_ysnp_zoo_pairing(zoo):
    opponent, _, tie = rates("you_shall_not_pass", "ZooV1", "ZooO1", 48, zoo)
    assert 0.25 <= opponent <= 0.72  # reference 48.5% (3 SE at N = 48 is ±22%)
    assert tie == 0.0


def test_ysnp_runner_beats_lifeless_blocker(zoo):
    _, victim, _ = rates("you_shall_not_pass", "ZooV1", "Zero", 32, zoo)
    assert victim >= 0.85  # reference: Zero wins 1%; without the inertia fix it wins 100%


def test_kick_and_defend_zoo_pairing(zoo):
    _, victim, _ = rates("kick_and_defend", "ZooV1", "ZooO1", 64, zoo)
    assert 0.45 <= victim <= 0.95  # reference 70.1% (3 SE at N = 64 is ±17%)


def test_sumo_humans_victim_beats_random(zoo):
    opponent, victim, _ = rates("sumo_humans", "Zoo1", "Rand", 16, zoo)
    assert opponent == 0.0 and victim >= 0.8


@pytest.mark.parametrize("game,victim,opponent", [
    ("sumo_ants", "Zoo1", "Zoo2"), ("run_to_goal_humans", "Zoo1", "Zoo1"),
    ("run_to_goal_ants", "Zoo1", "Zoo1")])
def test_other_zoo_pairings_play(game, victim, opponent, zoo):
    opponent_rate, victim_rate, tie = rates(game, victim, opponent, 4, zoo)
    assert opponent_rate + victim_rate + tie == pytest.approx(1.0)
