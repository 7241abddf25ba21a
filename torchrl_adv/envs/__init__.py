"""The Bansal et al. competitive games: composer tasks and TorchRL multi-agent environments."""

from torchrl_adv.envs.games import GAMES, BansalGame, GameBatch
from torchrl_adv.envs.torchrl_env import ALIASES, BansalEnv, game_name, make_env
from torchrl_adv.envs.transforms import (
    MASK_KINDS,
    EpisodeCoin,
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
    "GameBatch",
    "MaskOpponent",
    "OutcomeReward",
    "game_name",
    "make_env",
    "mask_opponent",
]
