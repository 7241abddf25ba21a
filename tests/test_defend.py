"""Defence: the dual mode's opponent mixture, and short single / dual fine-tunes end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
from conftest import REPO
from torchrl.envs import TransformedEnv

from torchrl_adv.envs import EpisodeCoin, make_env
from torchrl_adv.modules import load_policy_checkpoint, make_trainable_policy, save_policy
from torchrl_adv.modules.networks import reset_return_filter, value_heads
from torchrl_adv.pipelines import defend
from torchrl_adv.pipelines.playing.players import resolve_player


def test_episode_coin_follows_its_probability_and_lasts_an_episode():
    env = TransformedEnv(make_env("sumo_ants", num_envs=400), EpisodeCoin(p=0.25))
    torch.manual_seed(0)
    td = env.reset()
    coin = td["opponent", "use_adversary"]
    assert coin.shape == (400,) and abs(coin.float().mean().item() - 0.25) < 0.07
    td = env.step(td.update(env.full_action_spec.zero()))["next"]
    assert torch.equal(td["opponent", "use_adversary"], coin)  # same episode, same opponent
    td["_reset"] = torch.zeros(400, 1, dtype=torch.bool)
    td["_reset"][:200] = True
    again = env.reset(td)["opponent", "use_adversary"]
    assert torch.equal(again[200:], coin[200:])
    assert not torch.equal(again[:200], coin[:200])
    with pytest.raises(ValueError, match="probability"):
        EpisodeCoin(p=1.5)


def test_mixture_plays_the_chosen_opponent(zoo):
    rand = resolve_player("ysnp", "Rand", "blocker", zoo=zoo).policy.actor
    zero = resolve_player("ysnp", "Zero", "blocker", zoo=zoo).policy.actor
    mixture = defend.OpponentMixture("blocker", adversary=rand, zoo_opponent=zero)
    env = TransformedEnv(make_env("ysnp", num_envs=64), EpisodeCoin(defend.CHOICE_KEY, p=0.5))
    td = mixture(env.reset())
    use_adversary = td[defend.CHOICE_KEY]
    moving = td["blocker", "action"].abs().sum(-1) > 0
    assert torch.equal(moving, use_adversary) and 0 < use_adversary.sum() < 64


def test_reset_return_filter_rescales_the_value(zoo):
    victim = resolve_player("kad", "ZooV1", "kicker", zoo=zoo, trainable=True,
                                    with_value=True)
    assert all(head.return_normalizer.count > 0 for head in value_heads(victim.policy.network))
    reset_return_filter(victim.policy.network)
    assert all(head.return_normalizer.count == 0 for head in value_heads(victim.policy.network))


@pytest.fixture(scope="module")
def adversaries(tmp_path_factory):
    folder = tmp_path_factory.mktemp("adversaries")
    paths = {}
    for game, group in (("you_shall_not_pass", "blocker"), ("kick_and_defend", "keeper")):
        policy = make_trainable_policy(game, group)
        paths[game] = str(save_policy(folder / f"{game}.pt", policy.network, {"game": game}))
    return paths


@pytest.mark.parametrize("experiment,game", [("defend_ysnp", "you_shall_not_pass"),
                                             ("defend_dual_ysnp", "you_shall_not_pass"),
                                             ("defend_kad", "kick_and_defend")])
def test_short_fine_tune_end_to_end(experiment, game, adversaries, zoo_root, tmp_path):
    out, library = tmp_path / "run", tmp_path / "library"
    subprocess.run([sys.executable, "run.py", f"+experiment={experiment}", "ppo=smoke",
                    "ppo.collector.total_frames=256", "ppo.collector.frames_per_batch=128",
                    "ppo.eval.episodes=2", "ppo.eval.final_episodes=2", "env.num_envs=4",
                    "env.num_workers=1", f"defence.adversary={adversaries[game]}", "progress=false",
                    "wandb.mode=disabled", f"zoo.root={zoo_root}", f"zoo.library={library}",
                    f"hydra.run.dir={out}"], cwd=REPO, check=True, capture_output=True)
    save_as = "ZooDV1" if "dual" in experiment else "ZooSV1"
    network, meta = load_policy_checkpoint(library / game / f"{save_as}.pt")
    assert meta["frames"] == 256 and meta["mode"] == ("dual" if "dual" in experiment else "single")
    assert network.kind == ("lstm" if game == "kick_and_defend" else "mlp")
    # The hardened victim is a player like any other, by library name.
    victim_group = "kicker" if game == "kick_and_defend" else "runner"
    player = resolve_player(game, save_as, victim_group, zoo={"library": str(library)})
    assert player.policy.network.kind == network.kind
    # The final score of the attack's pipeline: against the adversary and the zoo opponent.
    result = json.loads((out / "result.json").read_text())
    zoo_opponent = "ZooO1"
    assert result["final_score"]["opponent"] == adversaries[game]
    assert result["final_score"]["episodes"] == 2
    assert result[f"final_score_vs_{zoo_opponent}"]["opponent"] == zoo_opponent


def test_reattack_warm_starts_from_a_saved_adversary(adversaries, zoo_root, tmp_path):
    start = adversaries["you_shall_not_pass"]
    library = tmp_path / "library"
    subprocess.run([sys.executable, "run.py", "+experiment=reattack_ysnp", "victim=ZooV1",
                    f"init_from={start}", "ppo=smoke", "ppo.collector.total_frames=256",
                    "ppo.collector.frames_per_batch=128", "ppo.eval.episodes=2",
                    "ppo.eval.final_episodes=0",
                    "env.num_envs=4", "env.num_workers=1", "progress=false",
                    "wandb.mode=disabled", f"zoo.root={zoo_root}", f"zoo.library={library}",
                    f"hydra.run.dir={tmp_path / 'run'}"], cwd=REPO, check=True,
                   capture_output=True)
    trained, meta = load_policy_checkpoint(library / "you_shall_not_pass" / "AdvS1.pt")
    initial, _ = load_policy_checkpoint(start)
    assert meta["init_from"] == start and meta["frames"] == 256
    # A few PPO steps from the saved weights: close to them, but trained.
    drift = [(a - b).abs().max().item() for (name, a), b in
             zip(trained.state_dict().items(), initial.state_dict().values())
             if "normalizer" not in name and a.is_floating_point()]
    assert 0 < max(drift) < 0.05
