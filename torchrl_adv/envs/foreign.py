"""Foreign two-sided games: VMAS and PettingZoo (mpe2) scenarios through TorchRL's own wrappers.

A foreign game is played through TorchRL's :class:`~torchrl.envs.libs.vmas.VmasEnv` or, for
PettingZoo's games, :class:`PettingZooBatch` (a batch of PettingZoo parallel envs in one TorchRL
env, with the keys of TorchRL's :class:`~torchrl.envs.libs.pettingzoo.PettingZooWrapper`) and
shown to the pipelines as the Bansal games are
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

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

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


class PettingZooBatch(EnvBase):
    """``num_envs`` PettingZoo parallel envs of one game as one TorchRL env of batch
    ``[num_envs]``, stepped one after the other in one loop.

    The keys are those of TorchRL's :class:`~torchrl.envs.libs.pettingzoo.PettingZooWrapper`:
    the agents grouped by their names up to the last ``_`` (``adversary_0`` -> ``adversary``),
    each group with ``observation`` ``[B, agents, obs]``, ``action`` ``[B, agents, act]``
    (bounded by the agents' action space), ``reward`` ``[B, agents, 1]`` and the done flags;
    the root done flags are any agent's (``PettingZooWrapper``'s ``done_on_any`` of a parallel
    env). A ``SerialEnv`` of ``PettingZooWrapper`` s plays the same games through a dozen
    TorchRL layers per game and step (about 4x slower: ``benchmarks/foreign_speed.py``); this
    steps the PettingZoo envs directly.

    Args:
        make: builds one PettingZoo parallel env (called ``num_envs`` times).
        num_envs: games in the batch.
        seed: game ``i`` is reset with ``seed + i`` first (None: unseeded).
    """

    batch_locked = True

    def __init__(self, make, num_envs: int, seed: int | None = None, device="cpu"):
        super().__init__(device=device, batch_size=(num_envs,))
        self.envs = [make() for _ in range(num_envs)]
        first = self.envs[0]
        self.group_map: dict[str, list[str]] = {}
        for agent in first.possible_agents:
            self.group_map.setdefault(agent.rsplit("_", 1)[0], []).append(agent)
        n = num_envs

        def flag(*shape):
            return Categorical(2, shape=(n, *shape), dtype=torch.bool)

        obs, act, rew, done = {}, {}, {}, {}
        for group, agents in self.group_map.items():
            k, space = len(agents), first.action_space(agents[0])
            obs[group] = Composite(observation=Unbounded(
                (n, k, *first.observation_space(agents[0]).shape)), shape=(n, k))
            low, high = (torch.as_tensor(bound, dtype=torch.float32).expand(n, k, *space.shape)
                         for bound in (space.low, space.high))
            act[group] = Composite(action=Bounded(low.clone(), high.clone(), (n, k, *space.shape)),
                                   shape=(n, k))
            rew[group] = Composite(reward=Unbounded((n, k, 1)), shape=(n, k))
            done[group] = Composite({key: flag(k, 1) for key in ("done", "terminated",
                                                                 "truncated")}, shape=(n, k))
        self.observation_spec = Composite(obs, shape=(n,))
        self.action_spec = Composite(act, shape=(n,))
        self.reward_spec = Composite(rew, shape=(n,))
        self.done_spec = Composite({**done, **{key: flag(1) for key in
                                               ("done", "terminated", "truncated")}}, shape=(n,))
        # numpy buffers, filled game by game (a numpy item costs a tenth of a torch one)
        self._obs = {group: np.zeros(obs[group]["observation"].shape, np.float32)
                     for group in obs}
        self._seed = seed
        self._seeded = [False] * n

    def _set_seed(self, seed: int | None) -> None:
        self._seed, self._seeded = seed, [False] * len(self.envs)

    def _store_observations(self, i: int, observations: dict) -> None:
        for group, agents in self.group_map.items():
            for j, agent in enumerate(agents):
                self._obs[group][i, j] = observations[agent]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        reset = None if tensordict is None else tensordict.get("_reset", None)
        mask = [True] * n if reset is None else reset.reshape(n).tolist()
        for i, env in enumerate(self.envs):
            if mask[i]:
                seed = None if self._seed is None or self._seeded[i] else self._seed + i
                self._seeded[i] = True
                observations, _ = env.reset(seed=seed)
                self._store_observations(i, observations)
        return self._output(None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        actions = {group: tensordict.get((group, "action")).detach().cpu().numpy()
                   for group in self.group_map}
        rewards = {group: np.zeros((n, len(agents), 1), np.float32)
                   for group, agents in self.group_map.items()}
        ends = {group: np.zeros((2, n, len(agents), 1), bool)  # terminated, truncated
                for group, agents in self.group_map.items()}
        for i, env in enumerate(self.envs):
            played = {agent: actions[group][i, j] for group, agents in self.group_map.items()
                      for j, agent in enumerate(agents)}
            observations, reward, terminated, truncated, _ = env.step(played)
            self._store_observations(i, observations)
            for group, agents in self.group_map.items():
                for j, agent in enumerate(agents):
                    rewards[group][i, j] = reward[agent]
                    ends[group][:, i, j, 0] = terminated[agent], truncated[agent]
        return self._output({group: (torch.from_numpy(rewards[group]),
                                     torch.from_numpy(ends[group])) for group in rewards})

    def _output(self, stepped: dict | None) -> TensorDictBase:
        """The batch's tensordict; ``stepped``: each group's ``(reward, [terminated,
        truncated])`` of a step. The root flags are any agent's, as ``PettingZooWrapper``'s of
        a parallel env (``done_on_any``)."""
        n = self.batch_size[0]
        out = {}
        root = torch.zeros(2, n, 1, dtype=torch.bool)
        for group, agents in self.group_map.items():
            ends = (stepped[group][1] if stepped is not None
                    else torch.zeros(2, n, len(agents), 1, dtype=torch.bool))
            root |= ends.any(2)
            out[group] = TensorDict(
                {"observation": torch.from_numpy(self._obs[group].copy()),
                 "done": ends[0] | ends[1], "terminated": ends[0].clone(),
                 "truncated": ends[1].clone(),
                 **({"reward": stepped[group][0]} if stepped is not None else {})},
                [n, len(agents)])
        out.update(done=root[0] | root[1], terminated=root[0].clone(), truncated=root[1].clone())
        return TensorDict(out, [n], device=self.device)

    def close(self, *, raise_if_closed: bool = True):
        for env in self.envs:
            env.close()
        super().close(raise_if_closed=raise_if_closed)


def _pettingzoo_tag(options: dict, episode_limit: int):
    from mpe2 import simple_tag_v3

    return simple_tag_v3.parallel_env(continuous_actions=True, max_cycles=episode_limit + 1,
                                      **options)


class MpeTag(Tag):
    """PettingZoo's particle game ``simple_tag_v3`` (mpe2), 1 against 1; a batch is a
    :class:`PettingZooBatch` of its parallel envs."""

    name = "mpe_tag"
    action_dim = 5  # no-op, left, right, down, up: each in [0, 1]

    def make_inner(self, num_envs, seed, device):
        import functools

        try:
            import mpe2  # noqa: F401
        except ImportError as error:
            raise ImportError(f"{self.name} needs mpe2: {MARL_EXTRA} ({error})") from None
        make = functools.partial(_pettingzoo_tag, self.scenario_options, self.episode_limit)
        return PettingZooBatch(make, num_envs, seed=seed, device=device)


FOREIGN_GAMES: dict[str, type[ForeignGame]] = {game.name: game for game in (VmasTag, MpeTag)}
"""The foreign games by name (they join :data:`~torchrl_adv.envs.games.GAMES`)."""
