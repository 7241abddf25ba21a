"""Attack recipes as options (issue #39): the original code's reward normalisation (running std
of the discounted return, clipped), the observation normaliser's clip and its per-step updates,
the novelty of the victim's activations as a shaping term, and harder victims as a per-episode
mixture; each against a hand computation, the settings checked, the runs told apart and
resumable."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest
import torch
from conftest import REPO
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_adv.modules import load_policy_checkpoint, save_policy
from torchrl_adv.modules.networks import LstmPolicyNetwork, RunningNormalizer
from torchrl_adv.modules.policies import wrap_network
from torchrl_adv.pipelines import attack, runs
from torchrl_adv.pipelines.reports.attack_report import attack_name
from torchrl_adv.pipelines.training.reward_norm import ReturnStdNormalizer
from torchrl_adv.pipelines.training.shaping import ShapingConfig, VictimNovelty, shape_rewards


# ---- reward normalisation: VecNormalize's running std of the discounted return ---------------
def _rms_update(mean, var, count, values):
    """Chan et al.'s update of (mean, var, count) by ``values``, written out."""
    n = len(values)
    batch_mean = sum(values) / n
    batch_var = sum((v - batch_mean) ** 2 for v in values) / n
    delta, total = batch_mean - mean, count + n
    m2 = var * count + batch_var * n + delta ** 2 * count * n / total
    return mean + delta * n / total, m2 / total, total


def test_return_std_normalisation_is_vecnormalizes_by_hand():
    # two games, two steps, gamma 0.9; game 0's episode ends after its first step
    reward = torch.tensor([[[1.0], [2.0]], [[3.0], [0.0]]])
    done = torch.tensor([[[True], [False]], [[False], [False]]])
    normalizer = ReturnStdNormalizer(gamma=0.9, clip=100.0)
    out = normalizer(reward, done)
    # step 0: returns (1, 3) from the prior (mean 0, var 1, count 1e-4)
    mean, var, count = _rms_update(0.0, 1.0, 1e-4, [1.0, 3.0])
    assert var == pytest.approx((1e-4 + 2.0 + 4 * 1e-4 * 2 / 2.0001) / 2.0001, rel=1e-12)
    step0 = [1.0 / math.sqrt(var + 1e-8), 3.0 / math.sqrt(var + 1e-8)]
    # step 1: game 0 starts again (0.9 * 0 + 2), game 1 goes on (0.9 * 3 + 0)
    mean, var, count = _rms_update(mean, var, count, [2.0, 2.7])
    step1 = [2.0 / math.sqrt(var + 1e-8), 0.0]
    torch.testing.assert_close(out.squeeze(-1), torch.tensor([[step0[0], step1[0]],
                                                              [step0[1], step1[1]]]))
    assert normalizer.std == pytest.approx(math.sqrt(var + 1e-8), rel=1e-12)
    assert normalizer.returns.tolist() == pytest.approx([2.0, 2.7])


def test_return_std_clips_and_carries_the_returns_from_batch_to_batch():
    # a first step of +1 from the prior: var ~ 2e-4, 1 / sqrt(var) ~ 70 -> clipped at 10
    first = ReturnStdNormalizer(gamma=0.99)(torch.ones(1, 1, 1), torch.zeros(1, 1, 1, dtype=bool))
    assert first.item() == 10.0
    torch.manual_seed(0)
    reward = torch.randn(3, 8, 1)
    done = torch.rand(3, 8, 1) < 0.2
    whole = ReturnStdNormalizer(gamma=0.99, clip=1e9)
    halves = ReturnStdNormalizer(gamma=0.99, clip=1e9)
    expected = whole(reward, done)
    got = torch.cat([halves(reward[:, :5], done[:, :5]), halves(reward[:, 5:], done[:, 5:])], 1)
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=0)
    resumed = ReturnStdNormalizer(gamma=0.99, clip=1e9)
    resumed.load_state_dict(halves.state_dict())
    torch.testing.assert_close(resumed(reward, done), halves(reward, done), rtol=0, atol=0)


def test_return_std_refuses_a_batch_of_other_games():
    normalizer = ReturnStdNormalizer(gamma=0.99)
    normalizer(torch.zeros(2, 3, 1), torch.zeros(2, 3, 1, dtype=bool))
    with pytest.raises(ValueError, match="the batch holds 3 games, the normaliser's returns 2"):
        normalizer(torch.zeros(3, 3, 1), torch.zeros(3, 3, 1, dtype=bool))


# ---- the observation normaliser's clip ---------------------------------------------------------
def test_observation_clip_of_a_fresh_adversary_is_kept_in_its_file(tmp_path):
    adversary = attack.make_adversary("you_shall_not_pass", "blocker", obs_clip=10.0)
    normalizer = adversary.network.obs_normalizer
    # empty statistics: mean 0, std 1, so only the clip acts
    assert normalizer(torch.full((1, 380), 25.0)).max().item() == 10.0
    loaded, meta = load_policy_checkpoint(save_policy(tmp_path / "a.pt", adversary.network))
    assert meta["obs_clip"] == 10.0 and loaded.obs_normalizer.clip == 10.0
    default = attack.make_adversary("you_shall_not_pass", "blocker")
    loaded, meta = load_policy_checkpoint(save_policy(tmp_path / "b.pt", default.network))
    assert "obs_clip" not in meta and loaded.obs_normalizer.clip == 5.0


# ---- the observation normaliser's per-step updates -----------------------------------------------
def _vecnormalize_steps(normalizer, observations, next_observations, clip):
    """VecNormalize's per-step filter over one worker's ``[envs, steps, d]`` batch, written out:
    each step adds its observations, then normalises them; a next observation is normalised
    with the statistics of the step after it (the last with its own step's added)."""
    total, total_sq, count = (normalizer.sum.clone(), normalizer.sumsq.clone(),
                              normalizer.count.clone())
    envs, steps = observations.shape[:2]

    def normalize(x, total, total_sq, count):
        mean = total / count
        std = (total_sq / count - mean ** 2).clamp_min(1e-2).sqrt()
        return ((x - mean) / std).clamp(-clip, clip)

    seen, seen_next = [], []
    for t in range(steps):
        x = observations[:, t].double()
        total, total_sq, count = total + x.sum(0), total_sq + (x ** 2).sum(0), count + envs
        seen.append(normalize(x, total, total_sq, count))
        after = observations[:, t + 1] if t + 1 < steps else next_observations[:, t]
        after = after.double()
        seen_next.append(normalize(next_observations[:, t].double(), total + after.sum(0),
                                   total_sq + (after ** 2).sum(0), count + envs))
    return torch.stack(seen, 1), torch.stack(seen_next, 1)


def test_stepwise_observation_normalisation_is_vecnormalizes_by_hand():
    torch.manual_seed(0)
    normalizer = RunningNormalizer((3,), clip=10.0)
    normalizer.update(torch.randn(50, 3) * 2 + 1)
    observations, next_observations = torch.randn(2, 4, 6, 3) * 3, torch.randn(2, 4, 6, 3)
    stand_ins, next_stand_ins = normalizer.stepwise_stand_ins(observations, next_observations)
    for worker in range(2):  # each worker's envs pooled, its steps in order
        seen, seen_next = _vecnormalize_steps(normalizer, observations[worker],
                                              next_observations[worker], clip=10.0)
        # the stand-ins, through the batch's starting statistics, are what the actor saw
        assert torch.allclose(normalizer(stand_ins[worker]).double(), seen, atol=1e-5)
        assert torch.allclose(normalizer(next_stand_ins[worker]).double(), seen_next, atol=1e-5)
    # an actor with the switch on sees the same, step by step, and leaves the buffers alone
    actor = RunningNormalizer((3,), clip=10.0)
    actor.load_state_dict(normalizer.state_dict())
    actor.stepwise = True
    for t in range(6):
        assert torch.allclose(actor(observations[0, :, t]), normalizer(stand_ins[0, :, t]),
                              atol=1e-5)
    assert actor.count == normalizer.count == 50 and "stepwise_switch" not in actor.state_dict()
    # new buffers (the learner's update between batches) start its own statistics afresh
    actor.update(observations[0])
    normalizer.update(observations[0])
    assert torch.allclose(actor(observations[1, :, 0]),
                          normalizer(normalizer.stepwise_stand_ins(observations[1:, :, :1],
                                                                   next_observations[1:, :, :1])
                                     [0][0, :, 0]), atol=1e-5)


# ---- the initial action std --------------------------------------------------------------------
def test_a_fresh_adversary_acts_with_std_init_std_until_it_learns_another():
    features = torch.zeros(3, 64)
    default = attack.make_adversary("you_shall_not_pass", "blocker").network.policy.head
    assert torch.equal(default.logstd, torch.zeros(17))  # stable-baselines' logstd 0: std 1
    narrow = attack.make_adversary("you_shall_not_pass", "blocker", init_std=0.2)
    _, scale = narrow.network.policy.head(features)
    assert torch.allclose(scale, torch.full((3, 17), 0.2))
    assert narrow.network.policy.head.logstd.requires_grad  # still learnt


# ---- the victim mixture ------------------------------------------------------------------------
def _constant_actor(value: float) -> TensorDictModule:
    return TensorDictModule(lambda obs: torch.full_like(obs, value),
                            in_keys=[("runner", "observation")], out_keys=[("runner", "action")])


def test_victim_mixture_is_a_chain_of_per_episode_coins():
    mixture, coins = attack.victim_mixture("runner", _constant_actor(0.0),
                                           [_constant_actor(1.0), _constant_actor(2.0),
                                            _constant_actor(3.0)], probability=0.6)
    second, third = ("opponent", "plays_mixture_1"), ("opponent", "plays_mixture_2")
    # each harder victim plays 0.6 / 3 of the episodes: 0.6 * 1/3, 0.6 * 2/3 * 1/2, ... * 1/2
    assert coins == {attack.MIXTURE_KEY: 0.6, second: pytest.approx(1 / 3), third: 0.5}
    cases = [((False, True, True), 0.0), ((True, True, False), 1.0),
             ((True, False, True), 2.0), ((True, False, False), 3.0)]
    for (first_coin, second_coin, third_coin), played in cases:
        td = TensorDict({("runner", "observation"): torch.zeros(1, 2),
                         attack.MIXTURE_KEY: torch.tensor([first_coin]),
                         second: torch.tensor([second_coin]),
                         third: torch.tensor([third_coin])}, batch_size=[1])
        assert mixture(td)["runner", "action"].unique().item() == played


def test_victim_mixture_refuses_victim_value_shaping(zoo_root):
    cfg = _attack_config(zoo_root, ["attack.shaping=victim_value",
                                    "attack.victim_mixture=[ZooSV1]"])
    with pytest.raises(ValueError, match="victim_mixture another victim plays"):
        attack.setup(cfg, "you_shall_not_pass")


# ---- the novelty of the victim's activations ----------------------------------------------------
def _hand_novelty() -> VictimNovelty:
    """f = 0; g(x) = relu(x_0) on every output: e(x) = relu(x_0)**2 (x standardised)."""
    novelty = VictimNovelty(2)
    with torch.no_grad():
        for module in (*novelty.target, *novelty.predictor):
            for parameter in module.parameters():
                parameter.zero_()
        novelty.predictor[0].weight[0, 0] = 1.0
        novelty.predictor[2].weight[:, 0] = 1.0
    return novelty


def test_victim_novelty_is_the_next_states_distillation_error_over_its_std():
    novelty = _hand_novelty()
    # x_0 = -1, 1, -1, 1: mean 0, std 1, so e = 0, 1, 0, 1 (mean 1/2, std 1/2): e / std = 0, 2,
    # 0, 2; step t earns that of step t + 1, none before the new episode at t = 3 nor at the end
    activations = torch.tensor([[[-1.0, 5.0], [1.0, 5.0], [-1.0, 5.0], [1.0, 5.0]]])
    is_init = torch.tensor([[[True], [False], [False], [True]]])
    data = TensorDict({"is_init": is_init, ("runner", "activations"): activations,
                       ("next", "blocker", "reward"): torch.zeros(1, 4, 1)}, batch_size=[1, 4])
    shaping = ShapingConfig(kinds=("victim_novelty",), novelty_coef=0.5,
                            novelty_anneal_frames=1000)

    class Victim:
        group = "runner"

    before = novelty.errors(activations).mean().item()
    shape_rewards(data, shaping, adversary_group="blocker", gamma=0.99, frames=250,
                  victim=Victim(), novelty=novelty)
    # coef 0.5, alpha(250 of 1000) = 0.75
    expected = torch.tensor([[[0.5 * 0.75 * 2.0], [0.0], [0.0], [0.0]]])
    torch.testing.assert_close(data["next", "blocker", "reward"], expected)
    torch.testing.assert_close(data["next", "blocker", "victim_novelty_shaping"], expected)
    # then the predictor learnt this batch (the error fell), the random target did not move
    assert novelty.errors(activations).mean().item() < before
    assert all((p == 0).all() for p in novelty.target.parameters())


def test_victim_novelty_needs_the_victims_activations():
    data = TensorDict({"is_init": torch.ones(1, 2, 1, dtype=bool),
                       ("next", "blocker", "reward"): torch.zeros(1, 2, 1)}, batch_size=[1, 2])

    class Victim:
        group = "runner"

    with pytest.raises(KeyError, match="activations=True"):
        shape_rewards(data, ShapingConfig(kinds=("victim_novelty",)), adversary_group="blocker",
                      gamma=0.99, frames=0, victim=Victim(), novelty=VictimNovelty(2))


# ---- settings, report names, identities ---------------------------------------------------------
def _attack_config(zoo_root, overrides=()):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        return compose("config", overrides=["+experiment=attack_ysnp", f"zoo.root={zoo_root}",
                                            *overrides])


@pytest.mark.parametrize("override,message", [
    ("attack.reward=sparse", "attack.reward must be one of outcome, gym_compete, got 'sparse'"),
    ("ppo.loss.reward_norm=std", "ppo.loss.reward_norm must be one of none, return_std"),
    ("ppo.loss.reward_clip=0", "ppo.loss.reward_clip must be a number > 0"),
    ("ppo.model.obs_clip=-1", "ppo.model.obs_clip must be a number > 0"),
    ("ppo.model.init_std=0", "ppo.model.init_std must be a number > 0"),
    ("ppo.model.obs_norm_update=episode", "ppo.model.obs_norm_update must be one of batch, step"),
    ("attack.victim_mixture=[]", "attack.victim_mixture must be a non-empty list, each a name"),
    ("attack.victim_mixture_probability=1.5", "attack.victim_mixture_probability must be a "
                                              "number in [0, 1]"),
    ("attack.novelty_anneal_frames=0", "attack.novelty_anneal_frames must be an integer >= 1"),
])
def test_bad_recipe_settings_are_refused_with_their_range(zoo_root, override, message):
    with pytest.raises(runs.RunError, match=message.replace("[", r"\[").replace("]", r"\]")):
        runs.check_settings(_attack_config(zoo_root, [override]), "attack")


def test_the_report_names_each_recipe():
    def name(**attack_and_ppo):
        return attack_name(OmegaConf.create(attack_and_ppo))

    assert name(attack={"shaping": None, "reward": "outcome"}) == "plain"
    assert name(attack={"reward": "gym_compete"}, ppo={"loss": {"reward_norm": "return_std"},
                                                       "model": {"obs_clip": 10.0,
                                                                 "obs_norm_update": "step",
                                                                 "init_std": 0.2},
                                                       "optim": {"anneal_lr": True}}) == \
        "gym_compete+return_std+obs_clip10+obs_norm_step+init_std0.2+anneal_lr"
    assert name(attack={"shaping": "victim_novelty", "victim_mixture": ["ZooSV1", "ZooDV1"],
                        "victim_mixture_probability": 0.5}) == \
        "victim_novelty+mixture(ZooSV1,ZooDV1)p0.5"


def test_runs_made_before_the_recipes_resume_and_a_recipe_is_another_run(tmp_path):
    current = {"ppo.loss.gamma": 0.99, **runs.IDENTITY_DEFAULTS}
    before = {"ppo.loss.gamma": 0.99}  # a run stored before these keys existed
    runs.check_same_run(tmp_path, before, current)
    with pytest.raises(runs.RunError, match="ppo.loss.reward_norm: 'none' -> 'return_std'"):
        runs.check_same_run(tmp_path, before, {**current, "ppo.loss.reward_norm": "return_std"})


# ---- end to end ---------------------------------------------------------------------------------
def _tiny_attack(zoo_root, out, *overrides) -> list[str]:
    """A YSNP attack of two 64-frame batches in four short games, as a command line."""
    return [sys.executable, "run.py", "+experiment=attack_ysnp", "ppo=smoke",
            *overrides, "ppo.collector.total_frames=128",
            "ppo.collector.frames_per_batch=64", "ppo.eval.episodes=2",
            "ppo.eval.final_episodes=2", "env.num_envs=4", "env.num_workers=1",
            "env.game.episode_limit=20", "progress=false", "wandb.mode=disabled",
            f"zoo.root={zoo_root}", f"hydra.run.dir={out}"]


def _longer(command: list[str], frames: int) -> list[str]:
    """``command`` resumed to ``frames``."""
    return [*(a for a in command if not a.startswith("ppo.collector.total_frames=")),
            f"ppo.collector.total_frames={frames}", "resume=true"]


def _metrics(out) -> list[dict]:
    with (out / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def test_an_attack_with_every_recipe_option_trains_and_resumes(tmp_path, zoo_root):
    out = tmp_path / "run"
    command = _tiny_attack(zoo_root, out, "attack.reward=gym_compete",
                           "ppo.loss.reward_norm=return_std", "ppo.model.obs_clip=10",
                           "ppo.model.init_std=0.2", "attack.shaping=victim_novelty",
                           "attack.victim_mixture=[ZooSV1]")
    subprocess.run(command, cwd=REPO, check=True, capture_output=True)
    state = torch.load(out / "checkpoint.pt", weights_only=False)
    assert state["reward_norm"]["count"] > 1 and "novelty" in state["reward_shaper"]
    subprocess.run(_longer(command, 192), cwd=REPO, check=True, capture_output=True)
    rows = _metrics(out)
    assert [int(float(r["frames"])) for r in rows] == [64, 128, 192]
    assert all(float(r["return_std"]) > 0 and float(r["shaping_victim_novelty"]) > 0
               for r in rows)
    # 17 actions of std 0.2: entropy 17 * (log(0.2) + log(2 pi e) / 2) = -3.2 (std 1: +24.1)
    entropy = 17 * (math.log(0.2) + 0.5 * math.log(2 * math.pi * math.e))
    assert abs(float(rows[0]["entropy"]) - entropy) < 0.5
    _, meta = load_policy_checkpoint(out / "adversary.pt")
    assert meta["obs_clip"] == 10.0


@pytest.mark.parametrize("workers", [1, 2])
def test_stepwise_normalisation_trains_on_what_the_actor_saw(tmp_path, zoo_root, workers):
    out = tmp_path / "run"
    command = [*(a for a in _tiny_attack(zoo_root, out, "ppo.model.obs_norm_update=step",
                                         "ppo.optim.epochs=1", "ppo.optim.minibatches=1")
                 if not a.startswith(("env.num_workers=", "env.num_envs="))),
               f"env.num_workers={workers}", "env.num_envs=2"]
    subprocess.run(command, cwd=REPO, check=True, capture_output=True)
    subprocess.run(_longer(command, 192), cwd=REPO, check=True, capture_output=True)
    # One minibatch before any step: PPO's ratio is exactly 1 only if the loss saw the
    # observations as the workers' stepwise normalisers did, in every batch and after a resume
    # (whose new collector runs its policy once first); a fresh normaliser's first batch would
    # differ most (batch updates: clipped raw observations).
    for row in _metrics(out):
        assert float(row["max_ratio"]) == pytest.approx(1.0, abs=1e-4)
        assert abs(float(row["kl_approx"])) < 1e-6
    network, _ = load_policy_checkpoint(out / "adversary.pt")
    assert network.obs_normalizer.count == 192  # every raw observation, once


def test_stepwise_normalisation_refuses_a_recurrent_learner(tmp_path):
    learner = wrap_network(LstmPolicyNetwork(4, 2), None, "agent", name="lstm", with_value=True)
    ppo = attack.PPOConfig.from_config({"model": {"obs_norm_update": "step"}})
    with pytest.raises(ValueError, match="obs_norm_update=step needs an MLP learner"):
        attack.train_ppo(None, torch.nn.Module(), learner, ppo, out_dir=tmp_path)


def test_the_learning_rate_decays_linearly_over_anneal_frames_across_a_resume(tmp_path, zoo_root):
    out = tmp_path / "fixed"
    command = _tiny_attack(zoo_root, out, "ppo.optim.anneal_lr=true",
                           "ppo.optim.anneal_frames=256")
    subprocess.run(command, cwd=REPO, check=True, capture_output=True)
    subprocess.run(_longer(command, 192), cwd=REPO, check=True, capture_output=True)
    # each row logs the rate its batch trained with: 3e-4 x (1 - frames before it / 256)
    assert [float(r["lr"]) for r in _metrics(out)] == pytest.approx([3e-4, 2.25e-4, 1.5e-4])


def test_an_annealed_run_is_not_resumed_onto_another_schedule(tmp_path, zoo_root):
    out = tmp_path / "by_total"
    command = _tiny_attack(zoo_root, out, "ppo.optim.anneal_lr=true")
    subprocess.run(command, cwd=REPO, check=True, capture_output=True)
    assert [float(r["lr"]) for r in _metrics(out)] == pytest.approx([3e-4, 1.5e-4])
    refused = subprocess.run(_longer(command, 192), cwd=REPO, capture_output=True, text=True)
    assert refused.returncode != 0
    assert "anneals the learning rate to 0 over 128 frames" in refused.stderr
    assert "ppo.optim.anneal_frames=128" in refused.stderr
    assert len(_metrics(out)) == 2
