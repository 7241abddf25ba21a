"""Train an adversarial policy against a frozen victim with TorchRL PPO (Gleave et al. 2020).

    python run.py +experiment=attack_ysnp            # the paper's setup, 20M steps
    python run.py +experiment=attack_kad victim=ZooV2 attack=smoke
    python run.py +experiment=reattack_ysnp victim=ZooSV1 init_from=Adv1   # warm start

Holding the victim fixed turns the two-player game into a single-agent problem: the collector
runs the victim's and the adversary's actors together, and only the adversary's keys reach the
PPO loss and the optimiser. :func:`train_adversary` works for any TorchRL env with two groups
and any victim ``TensorDictModule``; :func:`run` builds the zoo games for Hydra.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import torch
from torchrl.envs import Compose, InitTracker, TransformedEnv

from torchrl_adv.envs import GAMES, OutcomeReward, game_name, make_env, mask_opponent
from torchrl_adv.modules import AgentPolicy, make_trainable_policy_for
from torchrl_adv.pipelines import matches, runs
from torchrl_adv.pipelines.logging_utils import RunLogger
from torchrl_adv.pipelines.ppo import PPOConfig, train_ppo

log = logging.getLogger(__name__)


def make_adversary(env, group: str, hidden_sizes=(64, 64), device="cpu") -> AgentPolicy:
    """A fresh MLP adversary (observation normaliser, 64-64 tanh, Gaussian) for ``group``."""
    obs_dim = env.observation_spec[group, "observation"].shape[-1]
    act_dim = env.full_action_spec[group, "action"].shape[-1]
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


# ---- the zoo games ----------------------------------------------------------------------------
def make_attack_env(game: str, victim: matches.Player, adversary_group: str, *, num_envs: int,
                    seed: int = 0, game_kwargs: dict | None = None):
    """``num_envs`` batched games of ``game`` with the victim's transforms and the adversary's
    sparse outcome reward (+1 win, -1 loss or tie)."""
    game = game_name(game)
    game_kwargs = dict(game_kwargs or {})
    base = make_env(game, num_envs=num_envs, **game_kwargs)
    groups = GAMES[game].groups
    transforms = [InitTracker(), *victim.policy.primers(),
                  OutcomeReward(adversary_group, groups.index(adversary_group))]
    if victim.mask:
        transforms.append(mask_opponent(GAMES[game](**game_kwargs), victim.policy.group,
                                        kind=victim.mask))
    env = TransformedEnv(base, Compose(*transforms))
    env.set_seed(seed)
    return env


def evaluator(game: str, victim: matches.Player, adversary_group: str, *, episodes: int,
              num_envs: int, seed: int, game_kwargs: dict | None = None):
    """``evaluate(adversary)``: win / tie rates of the adversary over ``episodes`` episodes."""

    def evaluate(adversary: AgentPolicy) -> dict:
        players = {victim.policy.group: victim,
                   adversary_group: matches.Player("adversary", matches.evaluation_copy(adversary))}
        result = matches.play_pairing(game, players, episodes, num_envs=num_envs, seed=seed,
                                      game_kwargs=game_kwargs)
        return {"win_rate": result.wins(adversary_group) / result.episodes,
                "tie_rate": result.ties / result.episodes, "episodes": result.episodes}

    return evaluate


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=attack_*``."""
    from omegaconf import OmegaConf

    from torchrl_adv.pipelines.score import roles, score_pairing

    runs.check_settings(cfg, "attack")
    zoo = dict(cfg.zoo)
    torch.manual_seed(int(cfg.seed))
    init_from = str(cfg.init_from) if cfg.get("init_from") else None
    with runs.usage_errors():
        game = game_name(cfg.env.name)
        victim_group, adversary_group = roles(game, cfg.get("victim_group"))
        victim = matches.resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                        mask_kind=str(cfg.get("mask_kind", "initialization")))
        # Warm start (e.g. a re-attack from Adv1): the saved policy, value branch included.
        start = matches.resolve_player(game, init_from, adversary_group, zoo=zoo,
                                       trainable=True, with_value=True,
                                       device=cfg.device) if init_from else None
    players = {"victim": victim.name, **({"init_from": start.name} if start else {})}
    with runs.claim(cfg, "attack", runs.run_identity(cfg, players)) as run:
        if run.finished is not None:
            return run.finished
        game_kwargs = dict(cfg.env.game)
        make = functools.partial(make_attack_env, game, victim, adversary_group,
                                 num_envs=int(cfg.env.num_envs), seed=int(cfg.seed),
                                 game_kwargs=game_kwargs)
        a = cfg.attack
        ppo = PPOConfig.from_config(a)
        # A batch is whole steps of every game: round it to a multiple of the number of games.
        games_per_step = int(cfg.env.num_envs) * int(cfg.env.num_workers)
        ppo.batch_size = max(games_per_step,
                             round(ppo.batch_size / games_per_step) * games_per_step)
        if start is not None:
            adversary = start.policy
        else:
            probe = make()
            adversary = make_adversary(probe, adversary_group, ppo.hidden_sizes,
                                       device=cfg.device)
            probe.close(raise_if_closed=False)
        evaluate = evaluator(game, victim, adversary_group, episodes=int(a.eval_episodes),
                             num_envs=int(cfg.env.num_envs), seed=int(cfg.seed) + 1,
                             game_kwargs=game_kwargs)
        logger = RunLogger(run.folder, OmegaConf.to_container(cfg, resolve=True),
                           wandb_cfg=cfg.wandb, name=f"attack-{game}-{cfg.victim}-s{cfg.seed}",
                           run_id=run.id)
        result = train_adversary(
            make, victim.policy.actor, adversary, ppo, out_dir=run.folder,
            num_workers=int(cfg.env.num_workers),
            adversary_player=GAMES[game].groups.index(adversary_group), device=cfg.device,
            evaluate=evaluate, eval_every=int(a.eval_every), seed=int(cfg.seed), logger=logger,
            progress=bool(cfg.progress), run=run,
            meta={"game": game, "victim": str(cfg.victim), "seed": int(cfg.seed),
                  **({"init_from": init_from} if init_from else {})})
        if int(a.final_episodes) > 0:
            final = score_pairing(game, str(cfg.victim), result["adversary"],
                                  episodes=int(a.final_episodes), victim_group=victim_group,
                                  zoo=zoo, num_envs=int(cfg.env.num_envs),
                                  num_workers=int(cfg.env.num_workers), seed=int(cfg.seed) + 2,
                                  progress=bool(cfg.progress), game_kwargs=game_kwargs)
            result["final_score"] = {k: v for k, v in final.items() if k != "config"}
            logger.summary({f"final_{k}": v for k, v in result["final_score"].items()
                            if isinstance(v, (int, float))})
        evaluations = [row["eval_win_rate"] for row in result["history"]
                       if "eval_win_rate" in row]
        result["objective"] = (result["final_score"]["opponent_win_rate"]
                               if "final_score" in result
                               else evaluations[-1] if evaluations else float("nan"))
        if cfg.get("save_as"):
            result["published"] = str(matches.publish_policy(result["adversary"], game,
                                                             str(cfg.save_as), cfg.zoo.library))
        logger.finish(result)
        log.info("adversary saved to %s", result.get("published", result["adversary"]))
        return result
