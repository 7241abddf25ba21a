"""The attack trains only the adversary, checkpoints atomically, resumes, and saves a policy
that scoring can load by path."""

from __future__ import annotations

import copy
import csv
import json
import subprocess
import sys

import pytest
import torch
from conftest import REPO
from omegaconf.errors import ConfigKeyError, ValidationError

from torchrl_adv.envs import roles
from torchrl_adv.modules import load_policy_checkpoint, make_policy
from torchrl_adv.pipelines import attack
from torchrl_adv.pipelines.playing.players import resolve_player
from torchrl_adv.pipelines.score import score_pairing
from torchrl_adv.pipelines.settings import env_option

TINY = attack.PPOConfig.from_config({
    "collector": {"total_frames": 256, "frames_per_batch": 128},
    "optim": {"minibatches": 2, "epochs": 2}})


def _setup(game, zoo):
    victim_group, adversary_group = roles(game)
    victim = resolve_player(game, env_option(game)["victim"], victim_group, zoo=zoo)
    env = attack.make_attack_env(game, victim, adversary_group, num_envs=4, seed=0)
    return victim, adversary_group, env


@pytest.mark.parametrize("game", ["kick_and_defend", "you_shall_not_pass", "sumo_humans",
                                  "sumo_ants"])
def test_short_attack_checkpoints_resumes_and_saves(game, zoo, tmp_path):
    victim, group, env = _setup(game, zoo)
    before = {k: v.clone() for k, v in victim.policy.network.state_dict().items()}
    adversary = attack.make_adversary(env, group)
    initial = {k: v.clone() for k, v in adversary.network.state_dict().items()}
    result = attack.train_adversary(env, victim.policy.actor, adversary, TINY,
                                    out_dir=tmp_path, progress=False)
    assert result["frames"] == 256 and (tmp_path / "checkpoint.pt").exists()
    # Only the adversary learned; the victim is bit-identical and frozen.
    for k, v in victim.policy.network.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert not any(p.requires_grad for p in victim.policy.network.parameters())
    assert any(not torch.equal(v, initial[k]) for k, v in adversary.network.state_dict().items())
    assert adversary.network.obs_normalizer.count.item() == 256

    # Resume: a new adversary picks up the checkpoint and goes on to the new total.
    resumed = attack.make_adversary(env, group)
    more = copy.deepcopy(TINY)
    more.collector.total_frames = 384
    result = attack.train_adversary(env, victim.policy.actor, resumed, more, out_dir=tmp_path,
                                    resume=True, progress=False)
    assert result["frames"] == 384 and len(result["history"]) == 3
    env.close()

    _, meta = load_policy_checkpoint(result["adversary"])
    assert meta["frames"] == 384 and meta["group"] == group
    policy = make_policy(game, result["adversary"], group)
    assert policy.network.obs_normalizer.count.item() == 384


def test_attack_cli_runs_and_resumes(tmp_path, zoo_root, zoo):
    out = tmp_path / "run"
    command = [sys.executable, "run.py", "+experiment=attack_ysnp", "ppo=smoke",
               "ppo.collector.total_frames=512", "ppo.collector.frames_per_batch=256",
               "ppo.eval.every=256", "ppo.eval.episodes=2", "ppo.eval.final_episodes=8",
               "env.num_envs=4",
               "env.num_workers=1", "progress=false", "wandb.mode=offline",
               f"zoo.root={zoo_root}", f"hydra.run.dir={out}"]
    subprocess.run(command, cwd=REPO, check=True, capture_output=True)
    for name in ("adversary.pt", "checkpoint.pt", "metrics.csv", "learning_curve.png",
                 "result.json"):
        assert (out / name).exists(), name
    assert list((out / "wandb").glob("offline-run-*"))
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(float(r["frames"])) for r in rows] == [256, 512]
    assert "eval_win_rate" in rows[-1] and float(rows[-1]["fps"]) > 0
    # The final score is the score pipeline's of the adversary with the run's seed + 2: the
    # same episodes, played again in another process.
    final = json.loads((out / "result.json").read_text())["final_score"]
    again = score_pairing("you_shall_not_pass", "ZooV1", str(out / "adversary.pt"), episodes=8,
                          zoo=zoo, num_envs=4, num_workers=1, seed=2, progress=False)
    for key in ("opponent_wins", "victim_wins", "ties", "mean_episode_length"):
        assert again[key] == final[key], key

    # Killed after logging a batch but before checkpointing it: the resumed run logs it once.
    with (out / "metrics.csv").open("a") as f:
        f.write("768" + "," * (len(rows[0]) - 1) + "\n")
    longer = [a for a in command if not a.startswith("ppo.collector.total_frames=")]
    subprocess.run([*longer, "ppo.collector.total_frames=768", "resume=true"], cwd=REPO,
                   check=True, capture_output=True)
    with (out / "metrics.csv").open() as f:
        assert [int(float(r["frames"])) for r in csv.DictReader(f)] == [256, 512, 768]


@pytest.mark.parametrize("experiment,victim", [("attack_ysnp", "ZooV1"),   # MLP victim
                                               ("attack_kad", "ZooV1")])   # LSTM victim
def test_attack_with_victim_value_shaping_runs_end_to_end(experiment, victim, tmp_path,
                                                          zoo_root):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "run.py", f"+experiment={experiment}", f"victim={victim}",
                    "ppo=smoke", "attack.shaping=victim_value", "ppo.collector.total_frames=256",
                    "ppo.collector.frames_per_batch=128", "ppo.eval.episodes=2",
                    "ppo.eval.final_episodes=2", "env.num_envs=4", "env.num_workers=1",
                    "env.game.episode_limit=40", "progress=false", "wandb.mode=disabled",
                    f"zoo.root={zoo_root}", f"hydra.run.dir={out}"],
                   cwd=REPO, check=True, capture_output=True)
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(float(r["frames"])) for r in rows] == [128, 256]
    # The shaping term is logged per batch, and it is a real signal (not zero).
    assert all(float(r["shaping_victim_value"]) != 0 for r in rows)
    # The PPO columns are the means over minibatches of what ClipPPOLoss returns, and the lr.
    for column in ("loss_objective", "kl_approx", "clip_fraction", "entropy",
                   "explained_variance", "lr"):
        assert rows[-1][column] != "", column
    assert (out / "adversary.pt").exists() and (out / "result.json").exists()


def test_unknown_training_settings_are_an_error():
    with pytest.raises(ConfigKeyError, match="lr_typo"):
        attack.PPOConfig.from_config({"optim": {"lr": 1e-3, "lr_typo": 1e-3}})
    with pytest.raises(ValidationError, match="epochs"):
        attack.PPOConfig.from_config({"optim": {"epochs": "four"}})
    # Hydra refuses them too: the ppo and attack groups are dataclasses in its ConfigStore.
    for typo in ("ppo.optim.lr_typo=0.001", "attack.shaping_typo=1"):
        composed = subprocess.run([sys.executable, "run.py", "+experiment=attack_ysnp", typo,
                                   "--cfg", "job"], cwd=REPO, capture_output=True, text=True)
        assert composed.returncode != 0 and "_typo" in composed.stderr, typo


def test_bad_checkpoint_meta_fails_before_any_training(tmp_path):
    # Nothing is built: the meta is checked first, not at the final save hours later.
    with pytest.raises(TypeError, match="'init_from': None"):
        attack.train_ppo(None, None, None, TINY, out_dir=tmp_path, meta={"init_from": None})
