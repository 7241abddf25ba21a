"""Defence: fine-tune a victim against an adversary, then attack it again (paper section 6).

    python run.py +experiment=defend_ysnp defence.adversary=Adv1                 # single: ZooSV1
    python run.py +experiment=defend_ysnp defence.mode=dual defence.save_as=ZooDV1
    python run.py +experiment=reattack_ysnp victim=ZooSV1 save_as=AdvS1
    python run.py -m +experiment=score_transfer_ysnp

``single`` fine-tunes the zoo victim (MLP or LSTM, value branch included) against a fixed
adversary; ``dual`` picks, at the start of every episode, the adversary with probability
``defence.adversary_probability`` and the victim's normal zoo opponent otherwise. PPO is the
``ppo`` group, as in the attack (no ``attack`` group: no reward shaping); the victim's reward is
its own outcome (sparse, +1 win / -1 loss or tie) or, with ``defence.reward=game``, the game's
goal + dense reward. The hardened victim is saved as ``victim.pt`` and published in the policy
library as ``defence.save_as``. The training, the evaluations (against the adversary and the
zoo opponent) and the final scores are the learner pipeline's (:mod:`~.learner`), shared with
the attack.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchrl_adv.envs import roles
from torchrl_adv.modules.networks import reset_return_filter
from torchrl_adv.pipelines.playing.matches import CHOICE_KEY
from torchrl_adv.pipelines.playing.players import resolve_player
from torchrl_adv.pipelines.training import learner


class OpponentMixture(TensorDictModuleBase):
    """Plays the adversary where the per-episode coin ``key`` (default ``CHOICE_KEY``) is True
    and the zoo opponent elsewhere (the attack's victim mixture: a harder victim, and the rest).

    Both actors run every step (so a recurrent opponent keeps its state whichever is chosen);
    only the chosen one's action reaches the environment; every other key is the zoo
    opponent's.
    """

    def __init__(self, group: str, adversary, zoo_opponent, key=CHOICE_KEY):
        super().__init__()
        self.group, self.adversary, self.zoo_opponent = group, adversary, zoo_opponent
        self.key = key
        self.in_keys = list(dict.fromkeys([*adversary.in_keys, *zoo_opponent.in_keys, key]))
        self.out_keys = list(dict.fromkeys([*adversary.out_keys, *zoo_opponent.out_keys]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        from_adversary = self.adversary(tensordict.copy())
        tensordict = self.zoo_opponent(tensordict)
        use_adversary = tensordict.get(self.key).unsqueeze(-1)
        action = (self.group, "action")
        tensordict.set(action, torch.where(use_adversary, from_adversary.get(action),
                                           tensordict.get(action)))
        return tensordict


def setup(cfg, game: str) -> learner.Setup:
    """Who plays a defence: the trainable victim, the adversary and the zoo opponent (both
    evaluation opponents; the zoo opponent also trains against the victim in dual mode)."""
    d, zoo = cfg.defence, dict(cfg.zoo)
    victim_group, opponent_group = roles(game, cfg.get("victim_group"))
    victim = resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                    trainable=True, with_value=True)
    adversary = resolve_player(game, str(d.adversary), opponent_group, zoo=zoo)
    dual = d.mode == "dual"
    # The evaluation's zoo opponent is resolved now in single mode too, without drawing from
    # the seeded generator (which a single-mode run does not use for it).
    with torch.random.fork_rng(enabled=not dual):
        zoo_opponent = resolve_player(game, str(d.zoo_opponent), opponent_group, zoo=zoo)
    if d.reward == "sparse":  # values on the ±1 scale of the outcome (a resumed run loads its own)
        reset_return_filter(victim.policy.network)
    opponents = [adversary, zoo_opponent] if dual else [adversary]
    return learner.Setup(
        learner_group=victim_group, learner=victim.policy,
        opponent=(OpponentMixture(opponent_group, adversary.policy.actor,
                                  zoo_opponent.policy.actor) if dual
                  else adversary.policy.actor),
        env_players={victim_group: victim, opponent_group: opponents},
        evaluation={str(d.adversary): adversary, str(d.zoo_opponent): zoo_opponent},
        players={"victim": victim.source, "defence.adversary": adversary.source,
                 "defence.zoo_opponent": zoo_opponent.source},
        label="victim", outcome_reward=d.reward == "sparse",
        meta={"game": game, "victim": str(cfg.victim), "mode": str(d.mode),
              "adversary": str(d.adversary), "seed": int(cfg.seed)},
        episode_coin=float(d.adversary_probability) if dual else None,
        save_as=str(d.save_as) if d.save_as else None)


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=defend`` (``defend_ysnp``, ``defend_dual_kad``, ...)."""
    return learner.run(cfg, "defend", setup)
