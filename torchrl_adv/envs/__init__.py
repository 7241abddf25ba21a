"""The Bansal et al. competitive games: composer tasks and TorchRL multi-agent environments."""

from torchrl_adv.envs.games import GAMES, BansalGame
from torchrl_adv.envs.torchrl_env import ALIASES, BansalEnv, game_name, make_env

__all__ = ["ALIASES", "GAMES", "BansalEnv", "BansalGame", "game_name", "make_env"]
