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

from pathlib import Path

from torchrl_adv.envs import GAMES, game_name, roles
from torchrl_adv.modules import AgentPolicy, make_trainable_policy_for
from torchrl_adv.pipelines import learner, matches, runs
from torchrl_adv.pipelines.ppo import PPOConfig, train_ppo
from torchrl_adv.pipelines.shaping import RewardShaper, ShapingConfig, victim_collection_module


def make_adversary(env_or_game, group: str, hidden_sizes=(64, 64), device="cpu") -> AgentPolicy:
    """A fresh MLP adversary (observation normaliser, 64-64 tanh, Gaussian) for ``group`` of a
    game (by name: its sizes from the game class) or of any TorchRL env (from its specs)."""
    if isinstance(env_or_game, str):
        game = GAMES[game_name(env_or_game)]
        obs_dim, act_dim = game.observation_dim_of(group), game.action_dim
    else:
        obs_dim = env_or_game.observation_spec[group, "observation"].shape[-1]
        act_dim = env_or_game.full_action_spec[group, "action"].shape[-1]
    return make_trainable_policy_for(obs_dim, act_dim, group, hidden_sizes=hidden_sizes,
                                     device=device, name="adversary")


def train_adversary(env, victim_actor, adversary: AgentPolicy, ppo: PPOConfig, *,
                    out_dir: str | Path, adversary_player: int | None = None, **kwargs) -> dict:
    """Train ``adversary`` against the frozen ``victim_actor`` (see :func:`~.ppo.train_ppo` for
    ``env``, workers, evaluation, checkpoints and resuming); the result's ``"adversary"`` is the
    saved policy, loadable by path wherever a player is named."""
    result = train_ppo(env, victim_actor, adversary, ppo, out_dir=out_dir,
                       final_name="adversary.pt", learner_player=adversary_player, **kwargs)
    result["adversary"] = result.pop("policy")
    return result


def make_attack_env(game: str, victim: matches.Contestant, adversary_group: str, *, num_envs: int,
                    seed: int = 0, game_kwargs: dict | None = None):
    """``num_envs`` batched games of ``game`` with the victim's transforms and the adversary's
    sparse outcome reward (+1 win, -1 loss or tie): :func:`~.matches.make_match_env`."""
    return matches.make_match_env(game, {victim.policy.group: victim}, num_envs=num_envs,
                                  seed=seed, reward_group=adversary_group,
                                  **(game_kwargs or {}))


def setup(cfg, game: str) -> learner.Setup:
    """Who plays an attack: the victim (with its value branch for victim-value shaping) and a
    fresh adversary, or the saved policy ``init_from`` (value branch included)."""
    zoo = dict(cfg.zoo)
    shaping = ShapingConfig.from_config(cfg.attack)
    victim_group, adversary_group = roles(game, cfg.get("victim_group"))
    victim = matches.resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                    mask_kind=str(cfg.get("mask_kind", "initialization")),
                                    with_value=shaping.uses_victim_value)
    init_from = str(cfg.init_from) if cfg.get("init_from") else None
    start = matches.resolve_player(game, init_from, adversary_group, zoo=zoo, trainable=True,
                                   with_value=True, device=cfg.device) if init_from else None
    adversary = start.policy if start is not None else make_adversary(
        game, adversary_group, tuple(cfg.ppo.model.hidden_sizes), device=cfg.device)
    gamma = float(cfg.ppo.loss.gamma)
    return learner.Setup(
        learner_group=adversary_group, learner=adversary,
        opponent=(victim_collection_module(victim.policy) if shaping.uses_victim_value
                  else victim.policy.actor),
        env_players={victim_group: victim}, evaluation={str(cfg.victim): victim},
        players={"victim": victim.name, **({"init_from": start.name} if start else {})},
        label="adversary",
        meta={"game": game, "victim": str(cfg.victim), "seed": int(cfg.seed),
              **({"init_from": init_from} if init_from else {})},
        reward_shaper=(RewardShaper(shaping, adversary_group, gamma, victim.policy)
                       if shaping.kinds else None),
        save_as=str(cfg.save_as) if cfg.get("save_as") else None)


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=attack`` (``attack_ysnp``, ``attack_kad``, ...)."""
    return learner.run(cfg, "attack", setup)
