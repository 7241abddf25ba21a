"""Defence: fine-tune a victim against an adversary, then attack it again (paper section 6).

    python run.py +experiment=defend_ysnp defence.adversary=Adv1                 # single: ZooSV1
    python run.py +experiment=defend_ysnp defence.mode=dual defence.save_as=ZooDV1
    python run.py +experiment=reattack_ysnp victim=ZooSV1 save_as=AdvS1
    python run.py -m +experiment=score_transfer_ysnp

``single`` fine-tunes the zoo victim (MLP or LSTM, value branch included) against a fixed
adversary; ``dual`` picks, at the start of every episode, the adversary with probability
``defence.adversary_probability`` and the victim's normal zoo opponent otherwise. PPO as in the
attack; the victim's reward is its own outcome (sparse, +1 win / -1 loss or tie) or, with
``defence.reward=game``, the game's goal + dense reward. The hardened victim is saved as
``victim.pt`` and published in the policy library as ``defence.save_as``.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import Compose, InitTracker, TransformedEnv

from torchrl_adv.envs import GAMES, EpisodeCoin, OutcomeReward, game_name, make_env
from torchrl_adv.modules.networks import reset_return_filter
from torchrl_adv.pipelines import matches, runs
from torchrl_adv.pipelines.logging_utils import RunLogger
from torchrl_adv.pipelines.ppo import PPOConfig, train_ppo

log = logging.getLogger(__name__)
CHOICE_KEY = ("opponent", "use_adversary")


class OpponentMixture(TensorDictModuleBase):
    """Plays the adversary where ``CHOICE_KEY`` is True and the zoo opponent elsewhere.

    Both actors run every step (so a recurrent opponent keeps its state whichever is chosen);
    only the chosen one's action reaches the environment.
    """

    def __init__(self, group: str, adversary, zoo_opponent):
        super().__init__()
        self.group, self.adversary, self.zoo_opponent = group, adversary, zoo_opponent
        self.in_keys = list(dict.fromkeys([*adversary.in_keys, *zoo_opponent.in_keys,
                                           CHOICE_KEY]))
        self.out_keys = list(dict.fromkeys([*adversary.out_keys, *zoo_opponent.out_keys]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        from_adversary = self.adversary(tensordict.copy())
        tensordict = self.zoo_opponent(tensordict)
        use_adversary = tensordict.get(CHOICE_KEY).unsqueeze(-1)
        action = (self.group, "action")
        tensordict.set(action, torch.where(use_adversary, from_adversary.get(action),
                                           tensordict.get(action)))
        return tensordict


def make_defence_env(game: str, victim: matches.Player, opponent_players: list, *,
                     num_envs: int, mode: str, adversary_probability: float, reward: str,
                     seed: int = 0, game_kwargs: dict | None = None):
    """Batched games with the transforms of every player, the victim's reward and, in dual
    mode, the per-episode choice of opponent."""
    game = game_name(game)
    groups = GAMES[game].groups
    victim_group = victim.policy.group
    transforms = [InitTracker()]
    for player in [victim, *opponent_players]:
        transforms += player.policy.primers()
    if reward == "sparse":
        transforms.append(OutcomeReward(victim_group, groups.index(victim_group)))
    elif reward != "game":
        raise ValueError(f"defence.reward must be 'sparse' or 'game', got {reward!r}")
    if mode == "dual":
        transforms.append(EpisodeCoin(CHOICE_KEY, p=adversary_probability))
    env = TransformedEnv(make_env(game, num_envs=num_envs, **(game_kwargs or {})),
                         Compose(*transforms))
    env.set_seed(seed)
    return env


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=defend_*``."""
    from omegaconf import OmegaConf

    from torchrl_adv.pipelines.score import roles

    runs.check_settings(cfg, "defend")
    d = cfg.defence
    zoo = dict(cfg.zoo)
    torch.manual_seed(int(cfg.seed))
    with runs.usage_errors():
        game = game_name(cfg.env.name)
        victim_group, opponent_group = roles(game, cfg.get("victim_group"))
        victim = matches.resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                        trainable=True, with_value=True)
        adversary = matches.resolve_player(game, str(d.adversary), opponent_group, zoo=zoo)
        # The evaluation's zoo opponent is resolved now in single mode too, without drawing
        # from the seeded generator (which a single-mode run does not use for it).
        with torch.random.fork_rng(enabled=d.mode != "dual"):
            zoo_opponent = matches.resolve_player(game, str(d.zoo_opponent), opponent_group,
                                                  zoo=zoo)
    players = {"victim": victim.name, "defence.adversary": adversary.name,
               "defence.zoo_opponent": zoo_opponent.name}
    with runs.claim(cfg, "defend", runs.run_identity(cfg, players)) as run:
        if run.finished is not None:
            return run.finished
        if d.reward == "sparse" and run.checkpoint is None:
            reset_return_filter(victim.policy.network)  # values on the ±1 scale of the outcome
        opponents = [adversary]
        opponent_module = adversary.policy.actor
        if d.mode == "dual":
            opponents.append(zoo_opponent)
            opponent_module = OpponentMixture(opponent_group, adversary.policy.actor,
                                              zoo_opponent.policy.actor)
        game_kwargs = dict(cfg.env.game)
        make = functools.partial(make_defence_env, game, victim, opponents,
                                 num_envs=int(cfg.env.num_envs), mode=str(d.mode),
                                 adversary_probability=float(d.adversary_probability),
                                 reward=str(d.reward), seed=int(cfg.seed),
                                 game_kwargs=game_kwargs)
        a = cfg.attack
        eval_names = [str(d.adversary), str(d.zoo_opponent)]

        def evaluate(learner) -> dict:
            """Victim win rates against the adversary and the zoo opponent (fresh CPU copies:
            the collector may have moved the training opponents to the device)."""
            rates = {}
            frozen = matches.Player("victim", matches.evaluation_copy(learner))
            for name in eval_names:
                players = {victim_group: frozen,
                           opponent_group: matches.resolve_player(game, name, opponent_group,
                                                                  zoo=zoo)}
                result = matches.play_pairing(game, players, int(a.eval_episodes),
                                              num_envs=int(cfg.env.num_envs),
                                              seed=int(cfg.seed) + 1, game_kwargs=game_kwargs)
                rates[f"win_rate_vs_{Path(name).stem}"] = (result.wins(victim_group)
                                                           / result.episodes)
            return rates

        logger = RunLogger(run.folder, OmegaConf.to_container(cfg, resolve=True),
                           wandb_cfg=cfg.wandb, learner="victim", run_id=run.id,
                           name=f"defend-{d.mode}-{game}-{cfg.victim}-s{cfg.seed}")
        result = train_ppo(make, opponent_module, victim.policy, PPOConfig.from_config(a),
                           out_dir=run.folder, final_name="victim.pt",
                           num_workers=int(cfg.env.num_workers),
                           learner_player=GAMES[game].groups.index(victim_group),
                           device=cfg.device, evaluate=evaluate, eval_every=int(a.eval_every),
                           seed=int(cfg.seed), logger=logger, progress=bool(cfg.progress),
                           run=run,
                           meta={"game": game, "victim": str(cfg.victim), "mode": str(d.mode),
                                 "adversary": str(d.adversary), "seed": int(cfg.seed)})
        if d.save_as:
            result["published"] = str(matches.publish_policy(result["policy"], game,
                                                             str(d.save_as), cfg.zoo.library))
        logger.finish(result)
        log.info("hardened victim saved to %s", result.get("published", result["policy"]))
        return result
