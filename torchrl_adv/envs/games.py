"""The registry of the games: names, aliases and the players' roles.

The one place to add a game: its class (a :class:`~torchrl_adv.envs.task.BansalGame` in a
family file, or a :class:`~torchrl_adv.envs.foreign.ForeignGame` of another simulator) and an
entry in :data:`GAMES`.
"""

from __future__ import annotations

import difflib

from torchrl_adv.envs.foreign import FOREIGN_GAMES, ForeignGame
from torchrl_adv.envs.kick_and_defend import KickAndDefend
from torchrl_adv.envs.runners import RunToGoalAnts, RunToGoalHumans, YouShallNotPass
from torchrl_adv.envs.sumo import SumoAnts, SumoHumans
from torchrl_adv.envs.task import BansalGame

MUJOCO_GAMES: dict[str, type[BansalGame]] = {
    game.name: game
    for game in (KickAndDefend, YouShallNotPass, SumoHumans, SumoAnts, RunToGoalHumans,
                 RunToGoalAnts)
}
"""The Bansal et al. games (MuJoCo; the physics backends, the zoo)."""

GAMES: dict[str, type[BansalGame] | type[ForeignGame]] = {**MUJOCO_GAMES, **FOREIGN_GAMES}
"""Every game a pipeline plays: the MuJoCo games and the foreign ones."""

ALIASES = {
    "kad": "kick_and_defend",
    "ysnp": "you_shall_not_pass",
    "rtg_humans": "run_to_goal_humans",
    "rtg_ants": "run_to_goal_ants",
}


def game_name(name: str) -> str:
    """Canonical game name for a name or alias; a clear error for anything else."""
    name = ALIASES.get(name, name)
    if name not in GAMES:
        choices = sorted(GAMES) + sorted(ALIASES)
        close = difflib.get_close_matches(name, choices, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"Unknown game {name!r}.{hint} Choose one of: {', '.join(choices)}.")
    return name


def roles(game: str, victim_group: str | None = None) -> tuple[str, str]:
    """(victim group, opponent group) of a game; ``victim_group`` overrides the paper's victim
    (games without one, Run to Goal, take the first group)."""
    game_class = GAMES[game_name(game)]
    groups = game_class.groups
    victim = victim_group or game_class.victim_group or groups[0]
    if victim not in groups:
        raise ValueError(f"{game_class.name} has no group {victim!r}; its groups are {groups}.")
    return victim, groups[1 - groups.index(victim)]
