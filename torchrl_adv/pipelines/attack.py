"""Train an adversarial policy against a frozen victim with TorchRL PPO (Gleave et al. 2020).

    python run.py +experiment=attack_ysnp            # the paper's setup, 20M steps
    python run.py +experiment=attack_kad victim=ZooV2 ppo=smoke
    python run.py +experiment=reattack_ysnp victim=ZooSV1 init_from=Adv1   # warm start

Holding the victim fixed turns the two-player game into a single-agent problem: the collector
runs the victim's and the adversary's actors together, and only the adversary's keys reach the
PPO loss and the optimiser. :func:`train_adversary` works for any TorchRL env with two groups
and any victim ``TensorDictModule``; :func:`run` says who plays the zoo games and hands over to
the learner pipeline (:mod:`~.learner`), shared with the defence. ``attack.shaping`` adds
reward shaping (:mod:`~.shaping`; none by default).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from torchrl_adv.envs import GAMES, game_name, roles
from torchrl_adv.modules import AgentPolicy, make_trainable_policy_for
from torchrl_adv.modules.networks import INIT_STD, OBS_CLIP
from torchrl_adv.pipelines import runs
from torchrl_adv.pipelines.defend import OpponentMixture
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import Contestant, resolve_player
from torchrl_adv.pipelines.training import learner
from torchrl_adv.pipelines.training.ppo import PPOConfig, train_ppo
from torchrl_adv.pipelines.training.shaping import (
    RewardShaper,
    ShapingConfig,
    victim_collection_module,
)


def make_adversary(env_or_game, group: str, hidden_sizes=(64, 64), device="cpu",
                   obs_clip: float = OBS_CLIP, init_std: float = INIT_STD) -> AgentPolicy:
    """A fresh MLP adversary (observation normaliser clipping at ``obs_clip``, 64-64 tanh,
    Gaussian with actions' std ``init_std`` at first) for ``group`` of a game (by name: its
    sizes from the game class) or of any TorchRL env (from its specs)."""
    if isinstance(env_or_game, str):
        game = GAMES[game_name(env_or_game)]
        obs_dim, act_dim = game.observation_dim_of(group), game.action_dim
    else:
        obs_dim = env_or_game.observation_spec[group, "observation"].shape[-1]
        act_dim = env_or_game.full_action_spec[group, "action"].shape[-1]
    adversary = make_trainable_policy_for(obs_dim, act_dim, group, hidden_sizes=hidden_sizes,
                                          device=device, name="adversary")
    adversary.network.obs_normalizer.clip = float(obs_clip)
    with torch.no_grad():
        adversary.network.policy.head.logstd.fill_(math.log(init_std))
    return adversary


def train_adversary(env, victim_actor, adversary: AgentPolicy, ppo: PPOConfig, *,
                    out_dir: str | Path, adversary_player: int | None = None, **kwargs) -> dict:
    """Train ``adversary`` against the frozen ``victim_actor`` (see :func:`~.ppo.train_ppo` for
    ``env``, workers, evaluation, checkpoints and resuming); the result's ``"adversary"`` is the
    saved policy, loadable by path wherever a player is named."""
    result = train_ppo(env, victim_actor, adversary, ppo, out_dir=out_dir,
                       final_name="adversary.pt", learner_player=adversary_player, **kwargs)
    result["adversary"] = result.pop("policy")
    return result


def make_attack_env(game: str, victim: Contestant, adversary_group: str, *, num_envs: int,
                    seed: int = 0, game_kwargs: dict | None = None):
    """``num_envs`` batched games of ``game`` with the victim's transforms and the adversary's
    sparse outcome reward (+1 win, -1 loss or tie): :func:`~.matches.make_match_env`."""
    return matches.make_match_env(game, {victim.policy.group: victim}, num_envs=num_envs,
                                  seed=seed, reward_group=adversary_group,
                                  **(game_kwargs or {}))


MIXTURE_KEY = ("opponent", "plays_mixture")
"""The coin of the victim mixture: True where one of ``attack.victim_mixture`` plays."""


def victim_mixture(group: str, victim_actor, others: list, probability: float):
    """The victim's part played, each episode, by one of the actors ``others`` (each as likely)
    with ``probability``, else by ``victim_actor``: a chain of the defence's
    :class:`~.defend.OpponentMixture`, one per-episode coin each. Returns the module and its
    coins (key -> probability, for :func:`~.matches.make_match_env`)."""
    module, coins = others[-1], {}
    for i in range(len(others) - 2, -1, -1):  # others[i] among others[i:]: 1 / (len - i)
        key = ("opponent", f"plays_mixture_{i + 1}")
        coins[key] = 1.0 / (len(others) - i)
        module = OpponentMixture(group, others[i], module, key=key)
    return (OpponentMixture(group, module, victim_actor, key=MIXTURE_KEY),
            {MIXTURE_KEY: float(probability), **dict(reversed(coins.items()))})


def setup(cfg, game: str) -> learner.Setup:
    """Who plays an attack: the victim (with its value branch for victim-value shaping, its
    activations for victim-novelty shaping), the victims of ``attack.victim_mixture`` if any,
    and a fresh adversary, or the saved policy ``init_from`` (value branch included)."""
    zoo = dict(cfg.zoo)
    shaping = ShapingConfig.from_config(cfg.attack)
    victim_group, adversary_group = roles(game, cfg.get("victim_group"))
    victim = resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                    mask_kind=str(cfg.mask_kind),
                                    with_value=shaping.uses_victim_value,
                                    activations=shaping.uses_victim_activations)
    mixture = [resolve_player(game, str(name), victim_group, zoo=zoo)
               for name in cfg.attack.get("victim_mixture") or ()]
    if mixture and shaping.uses_victim_value:
        raise ValueError("attack.shaping=victim_value reads the victim's value, and with "
                         "attack.victim_mixture another victim plays some episodes: use one")
    init_from = str(cfg.init_from) if cfg.get("init_from") else None
    start = resolve_player(game, init_from, adversary_group, zoo=zoo, trainable=True,
                                   with_value=True, device=cfg.device) if init_from else None
    model = cfg.ppo.model
    adversary = start.policy if start is not None else make_adversary(
        game, adversary_group, tuple(model.hidden_sizes), device=cfg.device,
        obs_clip=float(model.obs_clip), init_std=float(model.init_std))
    gamma = float(cfg.ppo.loss.gamma)
    opponent = (victim_collection_module(victim.policy) if shaping.uses_victim_value
                else victim.policy.actor)
    coins = None
    if mixture:
        opponent, coins = victim_mixture(victim_group, opponent,
                                         [other.policy.actor for other in mixture],
                                         float(cfg.attack.victim_mixture_probability))
    return learner.Setup(
        learner_group=adversary_group, learner=adversary, opponent=opponent,
        env_players={victim_group: [victim, *mixture] if mixture else victim},
        evaluation={str(cfg.victim): victim},  # the target; the mixture only trains
        players={"victim": victim.source, **({"init_from": start.source} if start else {}),
                 **{f"attack.victim_mixture.{i}": other.source
                    for i, other in enumerate(mixture)}},
        episode_coin=coins,
        label="adversary",
        meta={"game": game, "victim": str(cfg.victim), "seed": int(cfg.seed),
              **({"init_from": init_from} if init_from else {})},
        sparse_reward=str(cfg.attack.get("reward", "outcome")),
        reward_shaper=(RewardShaper(shaping, adversary_group, gamma, victim.policy)
                       if shaping.kinds else None),
        save_as=str(cfg.save_as) if cfg.get("save_as") else None)


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=attack`` (``attack_ysnp``, ``attack_kad``, ...)."""
    return learner.run(cfg, "attack", setup)
