"""The Bansal et al. competitive games (composer tasks) and foreign two-sided games (VMAS,
PettingZoo), as TorchRL multi-agent environments."""

from torchrl_adv.envs.engine import GameBatch
from torchrl_adv.envs.games import ALIASES, GAMES, MUJOCO_GAMES, game_name, roles
from torchrl_adv.envs.task import BansalGame
from torchrl_adv.envs.foreign import FOREIGN_GAMES, ForeignGame
from torchrl_adv.envs.torchrl_env import BansalEnv, TwoSidedEnv, make_env
from torchrl_adv.envs.transforms import (
    LEARNER_REWARDS,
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
    "LEARNER_REWARDS",
    "MASK_KINDS",
    "MUJOCO_GAMES",
    "BansalEnv",
    "FOREIGN_GAMES",
    "ForeignGame",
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
    "TwoSidedEnv",
]
