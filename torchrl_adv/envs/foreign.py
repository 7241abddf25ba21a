"""Foreign two-sided games: VMAS and PettingZoo (mpe2) scenarios through TorchRL's own wrappers.

A foreign game is played through TorchRL's :class:`~torchrl.envs.libs.vmas.VmasEnv` or
:class:`~torchrl.envs.libs.pettingzoo.PettingZooWrapper` (a :class:`~torchrl.envs.SerialEnv`
of them for a batch) and shown to the pipelines as the Bansal games are
(:class:`~torchrl_adv.envs.torchrl_env.TwoSidedEnv`): one group per side, named by the scenario's own groups, each with
``observation`` ``[B, obs]``, ``action`` ``[B, act]`` in ``[-1, 1]`` (mapped onto the
scenario's action range), ``reward`` (the scenario's, also as ``dense_reward``;
``goal_reward`` 0), the done flags; the root the done flags and ``winner``, decided by the
game's outcome rule (:meth:`ForeignGame.outcome`). Every pipeline then plays it as it plays
the MuJoCo games: ``env=vmas_tag``, ``env=mpe_tag``.

The dependencies are the optional extra ``marl`` (``pip install torchrl-adv[marl]``); they
are imported only when a foreign game is built.
"""

from __future__ import annotations

import torch
from torchrl.data import Composite
from torchrl.envs import EnvBase, SerialEnv

from torchrl_adv.envs import checks

MARL_EXTRA = "pip install 'torchrl-adv[marl]' (or: pip install -c constraints.txt -e '.[marl]')"


def sides(env: EnvBase) -> dict[str, int]:
    """The groups of a TorchRL env's actions and how many agents each holds (the size of the
    group's dimension after the env's batch; 1 without one); a single-agent env has none."""
    batch_dims = len(env.batch_size)
    found = {}
    for key, spec in env.full_action_spec.items():
        if isinstance(spec, Composite) and "action" in spec.keys():
            found[key] = spec.shape[batch_dims] if len(spec.shape) > batch_dims else 1
    return found


def check_two_sides(env: EnvBase, groups: tuple[str, str], what: str) -> None:
    """Refuse an env that is not two sides of one agent each, named ``groups``."""
    found = sides(env)
    if sorted(found) != sorted(groups) or any(found[g] != 1 for g in groups):
        described = ", ".join(f"{g!r} ({n} agent{'s' * (n != 1)})" for g, n in found.items())
        raise ValueError(f"{what} has the action groups {described or 'none'}; a two-sided "
                         f"game needs two groups of one agent each, named {groups[0]!r} and "
                         f"{groups[1]!r}")


class ForeignGame:
    """A two-sided game of another simulator: the registry facts of
    :class:`~torchrl_adv.envs.task.BansalGame` (``name``, ``groups``, ``victim_group``, the
    sizes per group, ``action_bound``), how its TorchRL env is made and who wins.

    Args:
        episode_limit: steps before the time limit decides the game.
    """

    name: str
    groups: tuple[str, str]
    victim_group: str | None = None
    observation_dims: dict[str, int]
    action_dim: int
    action_bound = 1.0  # the policies act in [-1, 1]; TwoSidedEnv maps it onto the scenario's
    default_episode_limit = 50

    def __init__(self, episode_limit: int = default_episode_limit):
        self.episode_limit = checks.integer("episode_limit", episode_limit, 1,
                                            " (steps before the time limit)")

    @classmethod
    def observation_dim_of(cls, group: str) -> int:
        return cls.observation_dims[group]

    @classmethod
    def options(cls) -> dict:
        """The game's options with their defaults (the ``env.game`` block of its config)."""
        return {"episode_limit": cls.default_episode_limit}

    def make_inner(self, num_envs: int, seed: int | None, device) -> EnvBase:
        """The scenario's TorchRL env: ``num_envs`` games, batch size ``[num_envs]``."""
        raise NotImplementedError

    def outcome(self, rewards: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """``(decided, winner)`` of one step from each group's scenario reward ``[B]``: whether
        the step ends the episode with a winner, and that winner's index."""
        raise NotImplementedError

    def time_limit_winner(self) -> int:
        """The winner of an episode that reaches ``episode_limit`` undecided (-1: a tie)."""
        return -1


class Tag(ForeignGame):
    """Tag, one chaser (``adversary``) against one runner (``agent``) among two obstacles:
    the chaser wins by touching the runner (the scenario rewards it ``TAG_REWARD`` per touch),
    which ends the episode; the runner wins by not being touched for ``episode_limit``
    steps. No ties. The victim is the runner."""

    groups = ("adversary", "agent")
    victim_group = "agent"
    observation_dims = {"adversary": 12, "agent": 10}
    TAG_REWARD = 10.0
    scenario_options = {"num_good": 1, "num_adversaries": 1, "num_obstacles": 2}

    def outcome(self, rewards):
        decided = rewards["adversary"] >= self.TAG_REWARD
        return decided, torch.zeros_like(decided, dtype=torch.int64)

    def time_limit_winner(self) -> int:
        return 1


class VmasTag(Tag):
    """VMAS's ``simple_tag`` (its MPE port, torch-batched), 1 against 1."""

    name = "vmas_tag"
    action_dim = 2

    def make_inner(self, num_envs, seed, device):
        try:
            from torchrl.envs.libs.vmas import VmasEnv

            options = self.scenario_options
            return VmasEnv("simple_tag", num_envs=num_envs, continuous_actions=True,
                           max_steps=None, seed=seed, device=device,
                           num_good_agents=options["num_good"],
                           num_adversaries=options["num_adversaries"],
                           num_landmarks=options["num_obstacles"])
        except ImportError as error:
            raise ImportError(f"{self.name} needs VMAS: {MARL_EXTRA} ({error})") from None


def _pettingzoo_tag(options: dict, episode_limit: int):
    from mpe2 import simple_tag_v3
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    return PettingZooWrapper(simple_tag_v3.parallel_env(
        continuous_actions=True, max_cycles=episode_limit + 1, **options))


class MpeTag(Tag):
    """PettingZoo's particle game ``simple_tag_v3`` (mpe2), 1 against 1; a batch is TorchRL's
    :class:`~torchrl.envs.SerialEnv` of ``PettingZooWrapper`` s."""

    name = "mpe_tag"
    action_dim = 5  # no-op, left, right, down, up: each in [0, 1]

    def make_inner(self, num_envs, seed, device):
        import functools

        try:
            import mpe2  # noqa: F401
        except ImportError as error:
            raise ImportError(f"{self.name} needs mpe2: {MARL_EXTRA} ({error})") from None
        make = functools.partial(_pettingzoo_tag, self.scenario_options, self.episode_limit)
        env = SerialEnv(num_envs, make, device=device)
        if seed is not None:
            env.set_seed(seed)
        return env


FOREIGN_GAMES: dict[str, type[ForeignGame]] = {game.name: game for game in (VmasTag, MpeTag)}
"""The foreign games by name (they join :data:`~torchrl_adv.envs.games.GAMES`)."""
