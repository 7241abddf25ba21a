"""Foreign two-sided games (VMAS's and PettingZoo's tag) in the same pipelines as the MuJoCo
games; players read from a TorchRL actor's saved weights; bad input refused before work."""

from __future__ import annotations

import json
import pickle

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from test_reliability import hydra_run
from torch import nn
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal

from torchrl_adv.envs import make_env, roles
from torchrl_adv.envs.foreign import check_two_sides
from torchrl_adv.modules import (
    PolicyCheckpointError,
    load_policy_checkpoint,
    make_policy,
    make_trainable_policy,
    save_policy,
)
from torchrl_adv.pipelines import score
from torchrl_adv.pipelines.playing.players import resolve_player

pytest.importorskip("vmas")
pytest.importorskip("mpe2")

FOREIGN = ["vmas_tag", "mpe_tag"]
TINY_ATTACK = ["ppo=smoke", "ppo.collector.total_frames=64", "ppo.collector.frames_per_batch=32",
               "ppo.eval.every=64", "ppo.eval.episodes=2", "ppo.eval.final_episodes=2",
               "env.num_envs=2", "env.num_workers=1", "env.game.episode_limit=10",
               "progress=false", "wandb.mode=disabled"]


def chase(env):
    """A scripted chaser running at the runner (its relative position: observation 8:10), and
    a runner standing still, in the games' [-1, 1] actions."""
    def act(td):
        x, y = td["adversary", "observation"][..., 8:10].sign().unbind(-1)
        if env.action_dims[0] == 5:  # mpe2: no-op, left, right, down, up, each 0..1
            towards = torch.stack([-torch.ones_like(x), -x, x, -y, y], -1)
        else:
            towards = torch.stack([x, y], -1)
        td["adversary", "action"] = towards
        td["agent", "action"] = torch.zeros(*td.shape, env.action_dims[1])
        return td
    return act


@pytest.mark.parametrize("game", FOREIGN)
def test_foreign_game_is_won_by_the_first_tag_or_by_the_runner_at_the_time_limit(game):
    env = make_env(game, num_envs=4, seed=0, episode_limit=12)
    check_env_specs(env)
    assert env.group_map == {"adversary": ["adversary"], "agent": ["agent"]}
    chased = env.rollout(36, chase(env), break_when_any_done=False)["next"]
    still = env.rollout(36, lambda td: td.update({  # no tag but where an obstacle pushes
        "adversary": {"action": torch.zeros(4, env.action_dims[0])},
        "agent": {"action": torch.zeros(4, env.action_dims[1])}}), break_when_any_done=False)
    env.close()
    outcomes = []
    for played in (chased, still["next"]):
        done, winner = played["done"].squeeze(-1), played["winner"]
        tagged = played["adversary", "dense_reward"].squeeze(-1) >= 10
        assert torch.equal(done & (winner == 0), tagged)          # a tag ends it: chaser won
        assert (winner[~done] == -1).all()
        steps = torch.zeros(4, dtype=torch.int64)  # into the episode, for the time limit
        for t in range(36):
            steps += 1
            at_limit = done[:, t] & ~tagged[:, t]
            assert torch.equal(at_limit, ~tagged[:, t] & (steps == 12))
            assert (winner[:, t][at_limit] == 1).all()            # the runner won
            steps[done[:, t]] = 0
        outcomes.append((int(tagged.sum()), int((done & ~tagged).sum())))
    assert outcomes[0][0] > outcomes[1][0] and outcomes[1][1] >= 8


@pytest.mark.parametrize("game", FOREIGN)
def test_foreign_tiny_attack_end_to_end(game, tmp_path, zoo_root):
    result = hydra_run(["+experiment=attack", f"env={game}", "victim=Rand", *TINY_ATTACK],
                       tmp_path / "attack", zoo_root)
    assert result["frames"] == 64 and result["final_score"]["episodes"] == 2
    _, meta = load_policy_checkpoint(result["adversary"])
    assert (meta["game"], meta["group"]) == (game, "adversary")
    saved = json.loads((tmp_path / "attack" / "result.json").read_text())
    assert saved["final_score"]["opponent"] == result["adversary"]


def test_vmas_victim_trained_scored_analysed_and_fine_tuned(tmp_path, zoo_root):
    """The runner trained by the project's PPO against Rand (the attack with the roles
    swapped) is a victim: scored against the baselines, its activations analysed, fine-tuned
    against an adversary."""
    trained = hydra_run(["+experiment=attack", "env=vmas_tag", "victim_group=adversary",
                         "victim=Rand", *TINY_ATTACK], tmp_path / "victim", zoo_root)
    runner = trained["adversary"]
    assert load_policy_checkpoint(runner)[1]["group"] == "agent"
    scored = hydra_run(["+experiment=score", "env=vmas_tag", f"victim={runner}",
                        "opponent=Zero", "episodes=4", "env.num_envs=2", "progress=false"],
                       tmp_path / "score", zoo_root)
    assert scored["episodes"] == 4 and scored["victim_win_rate"] + scored["opponent_win_rate"] == 1
    density = hydra_run(["+experiment=activations", "env=vmas_tag", f"victim={runner}",
                         "normal_opponent=Rand", "opponents=[Zero]", "timesteps=60",
                         "gmm.components=[2]", "gmm.covariances=[diag]", "tsne.perplexity=5",
                         "tsne.per_opponent=30", "env.num_envs=2", "progress=false"],
                        tmp_path / "activations", zoo_root)
    assert set(density["opponents"]) >= {"Zero"}
    defended = hydra_run(["+experiment=defend", "env=vmas_tag", f"victim={runner}",
                          "defence.adversary=Rand", "defence.zoo_opponent=Zero",
                          "defence.save_as=null", *TINY_ATTACK], tmp_path / "defend", zoo_root)
    assert defended["final_score"]["episodes"] == 2


def saved_torchrl_actor(path, obs_dim=10, act_dim=2, num_cells=(32, 32)):
    """A TorchRL tutorial actor (MLP -> NormalParamExtractor -> TanhNormal), its state dict
    saved as such a user saves it."""
    net = nn.Sequential(MLP(in_features=obs_dim, out_features=2 * act_dim,
                            num_cells=list(num_cells), activation_class=nn.Tanh),
                        NormalParamExtractor())
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=[("agent", "observation")],
                         out_keys=[("agent", "loc"), ("agent", "scale")]),
        in_keys=[("agent", "loc"), ("agent", "scale")], out_keys=[("agent", "action")],
        distribution_class=TanhNormal, distribution_kwargs={"low": -1.0, "high": 1.0})
    torch.save(actor.state_dict(), path)
    return actor


def test_foreign_saved_torchrl_actor_plays_frozen_with_activations(tmp_path):
    path = tmp_path / "runner.pt"
    actor = saved_torchrl_actor(path)
    policy = make_policy("vmas_tag", str(path), "agent", activations=True,
                         architecture={"num_cells": [32, 32]})
    assert not any(p.requires_grad for p in policy.actor.parameters())
    td = make_env("vmas_tag", num_envs=3, seed=0).reset()
    from tensordict.nn import InteractionType, set_interaction_type

    with set_interaction_type(InteractionType.DETERMINISTIC):
        ours, theirs = policy.actor(td.clone()), actor(td.clone())
    assert torch.allclose(ours["agent", "action"], theirs["agent", "action"])
    assert ours["agent", "activations"].shape == (3, 64)
    summary = score.score_pairing("vmas_tag", str(path), "Rand", episodes=2, num_envs=2,
                                  zoo={"architecture": {"num_cells": [32, 32]}}, progress=False)
    assert summary["episodes"] == 2
    with pytest.raises(PolicyCheckpointError, match="do not fit the architecture"):
        make_policy("vmas_tag", str(path), "agent", architecture={"num_cells": [64]})
    with pytest.raises(PolicyCheckpointError, match="does not fit the adversary of vmas_tag"):
        make_policy("vmas_tag", str(path), "adversary", architecture={"num_cells": [32, 32]})


class _RunsCode:
    def __reduce__(self):
        return (open, (str(_RunsCode.target), "w"))


def test_foreign_malicious_policy_file_is_refused_without_running_it(tmp_path):
    _RunsCode.target = tmp_path / "pwned"
    path = tmp_path / "policy.pt"
    with open(path, "wb") as stream:
        pickle.dump({"0.0.weight": _RunsCode()}, stream)
    with pytest.raises(PolicyCheckpointError, match="cannot be read as weights only"):
        make_policy("vmas_tag", str(path), "agent", architecture={"num_cells": [32, 32]})
    assert not _RunsCode.target.exists()


def test_foreign_bad_input_is_refused_with_the_valid_choices(tmp_path):
    chaser = tmp_path / "chaser.pt"
    save_policy(chaser, make_trainable_policy("vmas_tag", "adversary").network,
                meta={"game": "vmas_tag", "group": "adversary"})
    with pytest.raises(ValueError, match="cannot play the adversary of mpe_tag: it was trained "
                                         "for vmas_tag, not mpe_tag"):
        make_policy("mpe_tag", str(chaser), "adversary")
    with pytest.raises(ValueError, match="trained as the adversary of vmas_tag, not as the agent "
                                         r"\(players of the agent: Rand, Zero, or a policy "):
        resolve_player("vmas_tag", str(chaser), "agent")
    with pytest.raises(ValueError, match=r"has no group 'blue'; its groups are \('adversary', "
                                         r"'agent'\)"):
        roles("vmas_tag", "blue")
    from torchrl.envs.libs.vmas import VmasEnv

    crowd = VmasEnv("simple_tag", num_envs=1, num_good_agents=1, num_adversaries=3)
    with pytest.raises(ValueError, match=r"'adversary' \(3 agents\), 'agent' \(1 agent\); a "
                                         "two-sided game needs two groups of one agent each"):
        check_two_sides(crowd, ("adversary", "agent"), "simple_tag with 3 chasers")
    with pytest.raises(ValueError, match="leave env.backend at batch"):
        make_env("vmas_tag", num_envs=1, backend="loop")
    with pytest.raises(ValueError, match="env.nthread=2: vmas_tag steps on one thread"):
        make_env("vmas_tag", num_envs=1, nthread=2)


def test_pettingzoo_batch_steps_as_torchrl_pettingzoo_wrappers_do():
    """PettingZooBatch (mpe_tag's batch) gives the observations, rewards and done flags that
    TorchRL's PettingZooWrapper gives of the same mpe2 games, seeds and actions: 40 steps
    through a time limit (max_cycles 15: every game truncated and reset) and a reset of one
    game alone."""
    import functools

    from mpe2 import simple_tag_v3
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from torchrl_adv.envs.foreign import PettingZooBatch

    make = functools.partial(simple_tag_v3.parallel_env, continuous_actions=True, max_cycles=15,
                             num_good=1, num_adversaries=1, num_obstacles=2)
    n, seed = 3, 7
    batch = PettingZooBatch(make, n, seed=seed)
    check_env_specs(batch)
    batch.set_seed(seed)  # check_env_specs played it: the first reset below is seeded again
    wrappers = [PettingZooWrapper(make()) for _ in range(n)]
    groups = {"adversary": 5, "agent": 5}

    def same(ours, theirs, i, keys):
        for key in keys:
            assert torch.allclose(ours[key][i].float(), theirs[key].float(), atol=1e-6), (key, i)

    group_keys = [(g, k) for g in groups for k in ("observation", "done", "terminated",
                                                   "truncated")]
    ours = batch.reset()
    theirs = [w.reset(seed=seed + i) for i, w in enumerate(wrappers)]
    for i in range(n):
        same(ours, theirs[i], i, [(g, "observation") for g in groups])
    generator = torch.Generator().manual_seed(0)
    resets = 0
    for t in range(40):
        action = {g: torch.rand(n, 1, dim, generator=generator) for g, dim in groups.items()}
        ours = batch.step(TensorDict({g: {"action": a} for g, a in action.items()}, [n]))["next"]
        for i, wrapper in enumerate(wrappers):
            stepped = wrapper.step(TensorDict(
                {g: TensorDict({"action": a[i]}, [1]) for g, a in action.items()}, []))["next"]
            same(ours, stepped, i, [*group_keys, *((g, "reward") for g in groups), "done",
                                    "terminated", "truncated"])
        mask = ours["done"].reshape(n).clone()
        if t == 24:
            mask[1] = True  # game 1 alone is reset mid-episode
        if mask.any():
            resets += int(mask.sum())
            ours = batch.reset(TensorDict({"_reset": mask.reshape(n, 1)}, [n]))
            for i in mask.nonzero().flatten().tolist():
                same(ours, wrappers[i].reset(), i, [(g, "observation") for g in groups])
    assert ours["agent", "observation"].abs().sum() > 0
    assert resets == 2 * n + 1  # at steps 15 and 30 every game, at 25 game 1
    batch.close()
    for wrapper in wrappers:
        wrapper.close()
