"""The Bansal et al. competitive games: composer tasks and TorchRL multi-agent environments."""

from torchrl_adv.envs.engine import GameBatch
from torchrl_adv.envs.games import ALIASES, GAMES, game_name, roles
from torchrl_adv.envs.task import BansalGame
from torchrl_adv.envs.torchrl_env import BansalEnv, make_env
from torchrl_adv.envs.transforms import (
    MASK_KINDS,
    EpisodeCoin,
    GoalReward,
    MaskOpponent,
    OutcomeReward,
    mask_opponent,
)

__all__ = [
    "ALIASES",
    "GAMES",
    "MASK_KINDS",
    "BansalEnv",
    "BansalGame",
    "EpisodeCoin",
    "GoalReward",
    "GameBatch",
    "MaskOpponent",
    "OutcomeReward",
    "game_name",
    "make_env",
    "mask_opponent",
    "roles",
]
