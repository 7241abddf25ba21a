"""The base task of the Bansal et al. (2018) competitive games, a dm_control composer task.

A :class:`BansalGame` owns the scene (arena and two :class:`~torchrl_adv.envs.entities.Walker`
entities), the reset placement, both players' rewards (goal and dense parts separately), the
termination and the outcome. It is a regular composer task (``composer.Environment(game)``
works), and its rules are written once, vectorised over a
:class:`~torchrl_adv.envs.engine.GameBatch` of scenes: the TorchRL environment steps many scenes
and judges them all in a few array operations, while the composer hooks use a batch of one. The
rules spell their array functions ``batch.xp.<numpy name>`` (:mod:`~torchrl_adv.envs.arrays`):
NumPy for the CPU backends, torch on the warp backend's device.

The game classes are also the registry of the games' facts: ``groups``, ``victim_group``,
``observation_dim``, ``action_dim`` and ``action_bound``. One file per family holds the games:
:mod:`~torchrl_adv.envs.runners` (You Shall Not Pass, Run to Goal),
:mod:`~torchrl_adv.envs.kick_and_defend`, :mod:`~torchrl_adv.envs.sumo`.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_env import specs

from torchrl_adv.envs import checks, entities
from torchrl_adv.envs.layout import Layout, Segment
from torchrl_adv.envs.backends import LoopBackend
from torchrl_adv.envs.engine import GameBatch, Outcome

GOAL_REWARD = 1000.0
# Constraint solvers a game may be built with: the scenes' PGS, and the two MuJoCo Warp has.
SOLVERS = ("PGS", "Newton", "CG")


@dataclasses.dataclass
class EpisodeState:
    """What a game keeps about each scene's episode, one row per scene.

    ``direction`` is the sign of each player's forward-progress reward (n × 2; +1 towards +x,
    0 for no forward term); ``touched`` whether the touch a rule asks about has happened. Both
    are arrays of the batch's namespace.
    """

    direction: typing.Any
    touched: typing.Any


class BansalGame(composer.Task):
    """A two-player zero-sum MuJoCo game of Bansal et al. (2018).

    Args:
        episode_limit: steps before the time limit decides the game (500 in every game).
        qpos_noise: scene reset: every joint position gets U(-qpos_noise, qpos_noise) added.
        qvel_noise: scene reset: every joint velocity is qvel_noise · N(0, 1).
        solver: MuJoCo's constraint solver (:data:`SOLVERS`); the scenes ask for PGS.
    """

    # ---- registry facts (class attributes; action_dim / action_bound follow player_class) ----
    name: str
    groups: tuple[str, str]
    victim_group: str | None = None  # the paper's victim; None where the game names none
    observation_dim: int
    player_class: type[entities.Walker] = entities.Humanoid
    action_dim: int = entities.Humanoid.num_actions
    action_bound: float = entities.Humanoid.ctrl_limit

    # ---- scene --------------------------------------------------------------------------------
    arena_class: type[entities.Field] = entities.Field
    timestep = 0.003
    n_sub_steps = 5
    # Torso pose of each player in the scene file: (pos, euler in degrees).
    start_poses: tuple = (((-1, 0, 1.4), (0, 0, 0)), ((1, 0, 1.4), (0, 0, 180)))
    # Game-specific observation values computed from the state, per player: (name, size).
    extras: tuple[tuple[str, int], ...] = ()
    # Sign of each player's forward-progress reward (+1 towards +x); 0 for no forward term.
    directions: tuple[float, float] = (1.0, -1.0)

    @classmethod
    def observation_dim_of(cls, group: str) -> int:
        """The observation size of ``group`` (the same for both players of a Bansal game)."""
        return cls.observation_dim

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.action_dim = cls.player_class.num_actions
        cls.action_bound = cls.player_class.ctrl_limit

    def __init__(self, episode_limit: int = 500, qpos_noise: float = 0.1,
                 qvel_noise: float = 0.1, solver: str = "PGS"):
        self.episode_limit = checks.integer("episode_limit", episode_limit, 1,
                                            " (control steps before the time limit)")
        self.qpos_noise, self.qvel_noise = float(qpos_noise), float(qvel_noise)
        self.solver = checks.choice("solver", solver, SOLVERS, " (MuJoCo's constraint solver)")
        self._arena = self.arena_class(timestep=self.timestep, solver=self.solver)
        self._attach_props()
        self.players = tuple(self.player_class(i) for i in range(2))
        for player, (pos, euler) in zip(self.players, self.start_poses):
            frame = self._arena.add_free_entity(player)
            frame.pos, frame.euler = pos, euler
        self._add_sensors()
        self.set_timesteps(control_timestep=self.n_sub_steps * self.timestep,
                           physics_timestep=self.timestep)
        self.segments = self._observation_segments()
        self.observation_dims = tuple(sum(s.size for s in segs) for segs in self.segments)
        assert self.observation_dims == (self.observation_dim,) * 2, self.observation_dims
        self._batch: GameBatch | None = None
        self._observables = {}
        for k, group in enumerate(self.groups):
            obs = observable.Generic(lambda physics, k=k: self._own_batch(physics)
                                     .observations()[k][0].astype(np.float64))
            obs.enabled = True
            self._observables[f"{group}/observation"] = obs

    def compile(self) -> mjcf.Physics:
        """A freshly compiled scene of this game."""
        return mjcf.Physics.from_mjcf_model(self._arena.mjcf_model)

    def _attach_props(self) -> None:
        """Attach entities that come before the players in model order (the KickAndDefend ball)."""

    def _add_sensors(self) -> None:
        """Add the contact sensors the rules read (after the players are attached)."""

    @property
    def root_entity(self):
        return self._arena

    @property
    def task_observables(self):
        return self._observables

    # ---- composer hooks (a batch of one around composer's physics) ---------------------------
    def _own_batch(self, physics) -> GameBatch:
        batch = self._batch
        if batch is None or batch.backend.datas[0] is not physics.data.ptr:
            batch = self._batch = GameBatch(self, LoopBackend([physics]))
        return batch

    def initialize_episode(self, physics, random_state):
        self._own_batch(physics).reset([0], [random_state])

    def before_step(self, physics, action, random_state):
        physics.data.ptr.ctrl[:] = action

    def after_step(self, physics, random_state):
        batch = self._own_batch(physics)
        batch.backend.sync()
        batch.advance()

    def get_reward_spec(self):
        return specs.Array(shape=(2,), dtype=np.float64, name="reward")

    def get_reward(self, physics):
        batch = self._own_batch(physics)
        return batch.goal[0] + batch.dense[0]

    def should_terminate_episode(self, physics):
        return bool(self._own_batch(physics).done[0])

    def get_discount(self, physics):
        return 0.0 if self.should_terminate_episode(physics) else 1.0

    # ---- observation layout ------------------------------------------------------------------
    def observation_layout(self, k: int) -> dict[str, slice]:
        """Name → slice of each segment of player ``k``'s observation."""
        slices, start = {}, 0
        for seg in self.segments[k]:
            slices[seg.name] = slice(start, start + seg.size)
            start += seg.size
        return slices

    def opponent_segments(self, k: int) -> list[str]:
        """Segments of player ``k``'s observation that describe the opponent's joint positions."""
        return [s.name for s in self.segments[k] if s.opponent]

    def initial_observation(self, k: int) -> np.ndarray:
        """Player ``k``'s observation in the scene's initial configuration (no reset noise)."""
        scratch = self.compile()
        batch = GameBatch(self, LoopBackend([scratch]))
        model = scratch.model.ptr
        batch.backend.set_state([0], model.qpos0[None], np.zeros((1, model.nv)))
        batch.record()
        self.fill_extras(batch)
        return batch.observations()[k][0]

    def _observation_segments(self) -> tuple[tuple[Segment, ...], ...]:
        raise NotImplementedError

    # ---- per-scene state ---------------------------------------------------------------------
    def model_ids(self, physics: mjcf.Physics, layout: Layout):
        """Model ids and state columns the game's rules need (ball, ring, ...), looked up once
        per batch."""
        return None

    def new_state(self, batch: GameBatch) -> EpisodeState:
        """The per-scene state of a new batch (before any reset)."""
        n, xp = len(batch), batch.xp
        return EpisodeState(direction=xp.tile(xp.asarray(self.directions, np.float64), (n, 1)),
                            touched=xp.zeros(n, bool))

    # ---- the rules (vectorised over a batch) -------------------------------------------------
    def place(self, batch: GameBatch, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
              random_states) -> None:
        """Game placement on top of the scene reset: edits ``qpos``/``qvel`` (NumPy, one row
        per scene of ``ids``, on the host) in place, drawing from each scene's own
        ``RandomState``."""

    def start_episodes(self, batch: GameBatch, ids) -> None:
        """Per-episode state of the scenes ``ids`` (an index array of the batch's namespace),
        after their reset state is recorded."""
        batch.state.touched[ids] = False

    def track_contacts(self, batch: GameBatch) -> None:
        """Update ``batch.state.touched`` from the scenes' contacts (games that need it)."""

    def fill_extras(self, batch: GameBatch) -> None:
        """Write the :attr:`extras` of every scene into ``batch.extras``."""

    def forward_rewards(self, batch: GameBatch):
        """(n, 2) forward progress of each centre of mass along the player's direction."""
        delta = (batch.com_x() - batch.com_before) * batch.state.direction
        return self.player_class.forward_reward(delta, self.timestep, self.n_sub_steps)

    def standing(self, batch: GameBatch, floor_height: float = 0.0):
        """(n, 2) whether each player's root is at least its standing height above the floor."""
        return batch.root()[:, :, 2] - floor_height >= self.player_class.stand_height

    def survive(self, batch: GameBatch):
        """(n, 2) the survive bonus: + while standing, - otherwise."""
        bonus = self.player_class.survive_bonus
        return batch.xp.where(self.standing(batch), bonus, -bonus)

    def dense_rewards(self, batch: GameBatch):
        """(n, 2) both players' dense rewards for the step just taken."""
        raise NotImplementedError

    def outcomes(self, batch: GameBatch) -> list[Outcome]:
        """The rules that end an episode, in precedence order (the first that holds decides)."""
        raise NotImplementedError


def win(name: str, mask, player: int) -> Outcome:
    """``player`` wins where ``mask`` holds: +G for it, -G for the other."""
    goal = np.full(2, -GOAL_REWARD)
    goal[player] = GOAL_REWARD
    return Outcome(name, mask, player, goal)
