"""The Bansal et al. (2018) competitive games as dm_control composer tasks.

A :class:`BansalGame` owns the scene (arena and two :class:`~torchrl_adv.envs.entities.Player`
entities), the reset placement, both players' rewards (goal and dense parts separately), the
termination and the outcome. It is a regular composer task (``composer.Environment(game)``
works), and its rules are written once, vectorised over a :class:`GameBatch` of compiled
scenes: the TorchRL environment steps many scenes and judges them all in a few array
operations, while the composer hooks use a batch of one.

Each step copies the raw MuJoCo arrays of every scene into one row of a flat state matrix
(``qpos, qvel, cinert, cvel, qfrc_actuator, cfrc_ext, subtree_com, ctrl, xmat``); the rules read
columns of it, and each player's observation is one precomputed column gather. The named
:class:`Segment` list of each game documents that layout and marks the opponent's parts.

Outcome convention: ``winner`` is the winning player's index (0 or 1), or -1 for a tie / no winner.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_env import specs

from torchrl_adv.envs import entities, fidelity

GOAL_REWARD = 1000.0
_BAD_STATE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS),
                            int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _BAD_STATE_WARNINGS.stop - _BAD_STATE_WARNINGS.start == 3  # BADQPOS, BADQVEL, BADQACC
# MjData fields copied into the flat state, with their width per model row.
_RAW_FIELDS = (("qpos", "nq", 1), ("qvel", "nv", 1), ("cinert", "nbody", 10),
               ("cvel", "nbody", 6), ("qfrc_actuator", "nv", 1), ("cfrc_ext", "nbody", 6),
               ("subtree_com", "nbody", 3), ("ctrl", "nu", 1), ("xmat", "nbody", 9))


@dataclasses.dataclass(frozen=True)
class Segment:
    """A named piece of a player's observation.

    ``index(layout, k)`` gives the columns of its values in the observation source (the flat
    state followed by the game's extras); ``opponent`` marks the pieces that describe the other
    player's joint positions (what masking freezes).
    """

    name: str
    size: int
    index: Callable[[Layout, int], np.ndarray]
    opponent: bool = False


class Layout:
    """Where everything lives in a compiled scene and in the flat state built from it."""

    def __init__(self, game: BansalGame, physics: mjcf.Physics):
        m = physics.model.ptr
        self.players = tuple(p.indices(physics) for p in game.players)
        self.geom_owner = np.full(m.ngeom, -1)
        for k, idx in enumerate(self.players):
            self.geom_owner[idx.geoms] = k
        self.offsets, start = {}, 0
        for name, count, width in _RAW_FIELDS:
            size = getattr(m, count) * width
            self.offsets[name] = slice(start, start + size)
            start += size
        self.width = start
        self.extras_width = 2 * sum(size for _, size in game.extras)
        self.qpos0 = m.qpos0.copy()
        self.root = np.array([[self.column("qpos", p.qpos.start + i) for i in range(3)]
                              for p in self.players])  # (2, 3) columns of x, y, z
        self.com_x = np.array([self.column("subtree_com", 3 * p.torso) for p in self.players])
        self.ctrl = np.array([self.offsets["ctrl"].start + np.arange(p.actuators.start,
                                                                     p.actuators.stop)
                              for p in self.players])  # (2, motors)
        self.cfrc = np.array([self.offsets["cfrc_ext"].start
                              + np.arange(6 * p.bodies.start, 6 * p.bodies.stop)
                              for p in self.players])  # (2, 6 * 13)
        self.torso_xmat = np.array([self.offsets["xmat"].start + 9 * p.torso + np.arange(9)
                                    for p in self.players])
        self.gather = tuple(np.concatenate([seg.index(self, k) for seg in game.segments[k]])
                            for k in range(2))

    def column(self, field: str, i: int) -> int:
        return self.offsets[field].start + i

    def field_index(self, field: str, k: int) -> np.ndarray:
        """Columns of player ``k``'s own entries of ``field``."""
        p = self.players[k]
        if field in ("qpos", "qvel"):
            rows = getattr(p, field)
        elif field == "qfrc_actuator":
            rows = p.qvel
        else:
            width = 10 if field == "cinert" else 6
            rows = slice(width * p.bodies.start, width * p.bodies.stop)
        return self.offsets[field].start + np.arange(rows.start, rows.stop)

    def other_qpos_index(self, k: int) -> np.ndarray:
        """Every qpos entry outside player ``k``'s range (the reference's ``other qpos``)."""
        own, qpos = self.players[k].qpos, self.offsets["qpos"]
        return np.concatenate([np.arange(qpos.start, qpos.start + own.start),
                               np.arange(qpos.start + own.stop, qpos.stop)])


def _own(field: str, size: int) -> Segment:
    return Segment(f"own_{field}", size, lambda lay, k: lay.field_index(field, k))


def _other_qpos(size: int) -> Segment:
    return Segment("other_qpos", size, lambda lay, k: lay.other_qpos_index(k), opponent=True)


class GameBatch:
    """Several compiled scenes of one game, stepped one by one and judged together.

    Holds the per-episode state of every scene as arrays (one row per scene): ``steps``,
    ``done``, ``winner``, ``invalid``, ``touched``, ``goal`` and ``dense`` (n × 2), and the
    game-specific ``radius`` (Sumo) and ``direction`` (each player's forward sign).
    """

    def __init__(self, game: BansalGame, physics: Sequence[mjcf.Physics]):
        self.game, self.physics = game, list(physics)
        self.layout = Layout(game, self.physics[0])
        n = len(self.physics)
        self.models = [p.model.ptr for p in self.physics]
        self.datas = [p.data.ptr for p in self.physics]
        self._sources = [tuple(getattr(d, name).reshape(-1) for name, _, _ in _RAW_FIELDS)
                         for d in self.datas]
        self.flat = np.zeros((n, self.layout.width))
        self.extras = np.zeros((n, self.layout.extras_width))
        self.steps = np.zeros(n, np.int64)
        self.done = np.zeros(n, bool)
        self.invalid = np.zeros(n, bool)
        self.touched = np.zeros(n, bool)
        self.winner = np.full(n, -1)
        self.goal, self.dense = np.zeros((n, 2)), np.zeros((n, 2))
        self.com_before = np.zeros((n, 2))
        self.direction = np.tile(np.asarray(game.directions, dtype=np.float64), (n, 1))
        self.radius = np.zeros(n)
        self.bad_states = np.zeros(n, np.int64)
        game.bind_batch(self)

    def __len__(self) -> int:
        return len(self.physics)

    # ---- per-scene work ----------------------------------------------------------------------
    def _record(self, i: int) -> None:
        np.concatenate(self._sources[i], out=self.flat[i])

    def _bad_state_count(self, i: int) -> int:
        return int(self.datas[i].warning.number[_BAD_STATE_WARNINGS].sum())

    def reset(self, indices, random_states) -> None:
        """New episodes in the scenes ``indices`` (scene reset noise, then the game's placement)."""
        for i, random_state in zip(indices, random_states):
            model, data = self.models[i], self.datas[i]
            qpos = self.layout.qpos0 + random_state.uniform(-0.1, 0.1, size=model.nq)
            qvel = 0.1 * random_state.randn(model.nv)
            self.game.place(self, i, qpos, qvel, random_state)
            data.qpos[:], data.qvel[:] = qpos, qvel
            mujoco.mj_forward(model, data)
            fidelity.update_contact_forces(model, data)
            self._record(i)
            self.steps[i], self.done[i], self.invalid[i], self.winner[i] = 0, False, False, -1
            self.goal[i], self.dense[i] = 0.0, 0.0
            self.touched[i] = False
            self.bad_states[i] = self._bad_state_count(i)
            self.game.start_episode(self, i)
        self.com_before[:] = self.flat[:, self.layout.com_x]
        self.game.fill_extras(self)

    def step(self, controls: np.ndarray) -> None:
        """One control step of every scene with ``controls`` (n × nu), then judge them all."""
        n_sub = self.game.n_sub_steps
        for i, (model, data) in enumerate(zip(self.models, self.datas)):
            data.ctrl[:] = controls[i]
            mujoco.mj_step(model, data, nstep=n_sub)
        self.advance()

    def advance(self) -> None:
        """After the physics moved: contact forces, flat state, rules, rewards and outcome."""
        self.com_before[:] = self.flat[:, self.layout.com_x]
        unstable = np.zeros(len(self), bool)
        for i, (model, data) in enumerate(zip(self.models, self.datas)):
            fidelity.update_contact_forces(model, data)
            self._record(i)
            # MuJoCo silently resets the data when it meets a bad state inside a substep.
            unstable[i] = self._bad_state_count(i) != self.bad_states[i]
        self.steps += 1
        self.game.track_contacts(self)
        unstable |= ~np.isfinite(self.flat).all(axis=1)
        if unstable.any():
            self.flat[unstable] = np.nan_to_num(self.flat[unstable], nan=0.0, posinf=0.0,
                                                neginf=0.0)
        self.game.fill_extras(self)
        self.goal[:] = 0.0
        self.dense[:] = self.game.dense_rewards(self)
        self.game.decide(self)
        if unstable.any():
            for i in np.flatnonzero(unstable):
                warnings.warn(f"{self.game.name}: the physics became non-finite or unstable at "
                              f"step {self.steps[i]}; the episode ends with no winner.",
                              RuntimeWarning, stacklevel=2)
            self.done[unstable], self.invalid[unstable], self.winner[unstable] = True, True, -1
            self.goal[unstable], self.dense[unstable] = 0.0, 0.0

    # ---- views for the rules -----------------------------------------------------------------
    def root(self) -> np.ndarray:
        """(n, 2, 3) root position of each player."""
        return self.flat[:, self.layout.root]

    def com_x(self) -> np.ndarray:
        """(n, 2) x of each player's centre of mass (subtree of its torso)."""
        return self.flat[:, self.layout.com_x]

    def costs(self) -> np.ndarray:
        """(n, 2) control cost plus contact cost of each player."""
        ctrl = self.flat[:, self.layout.ctrl]
        cfrc = self.flat[:, self.layout.cfrc]
        ctrl_sq = np.square(ctrl).sum(-1)
        if self.game.player_class is entities.Humanoid:
            return 0.1 * ctrl_sq + np.minimum(0.5e-6 * np.square(cfrc).sum(-1), 10.0)
        return 0.5 * ctrl_sq + 0.5e-3 * np.square(np.clip(cfrc, -1.0, 1.0)).sum(-1)

    def contacts(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Geom pairs (ncon × 2) and penetration distances of scene ``i``'s contacts."""
        data = self.datas[i]
        return data.contact.geom[:data.ncon], data.contact.dist[:data.ncon]

    def players_touching(self, i: int) -> bool:
        """Whether a geom of one player penetrates a geom of the other in scene ``i``."""
        pairs, dist = self.contacts(i)
        owners = self.layout.geom_owner[pairs]
        return bool(np.any((owners.sum(1) == 1) & (owners.min(1) >= 0) & (dist < 0)))

    def finish(self, mask: np.ndarray, winner, goal) -> None:
        """End the still-running episodes selected by ``mask`` with ``winner`` and ``goal``."""
        mask = mask & ~self.done
        if not mask.any():
            return
        self.done |= mask
        self.winner[mask] = np.broadcast_to(winner, mask.shape)[mask]
        self.goal[mask] = np.broadcast_to(goal, (len(mask), 2))[mask]

    def win(self, mask: np.ndarray, player: int) -> None:
        goal = np.full(2, -GOAL_REWARD)
        goal[player] = GOAL_REWARD
        self.finish(mask, player, goal)

    # ---- observations ------------------------------------------------------------------------
    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        """Both players' observations (n × dim, float32) for the current state."""
        source = np.concatenate([self.flat, self.extras], axis=1)
        cfrc = self.layout.offsets["cfrc_ext"]
        np.clip(source[:, cfrc], -1.0, 1.0, out=source[:, cfrc])
        return tuple(source[:, g].astype(np.float32) for g in self.layout.gather)


class BansalGame(composer.Task):
    """A two-player zero-sum MuJoCo game of Bansal et al. (2018).

    Args:
        episode_limit: steps before the time limit decides the game (500 in every game).
    """

    name: str
    groups: tuple[str, str]
    player_class: type[entities.Player] = entities.Humanoid
    arena_class: type[entities.Field] = entities.Field
    timestep = 0.003
    n_sub_steps = 5
    # Torso pose of each player in the scene file: (pos, euler in degrees).
    start_poses: tuple = (((-1, 0, 1.4), (0, 0, 0)), ((1, 0, 1.4), (0, 0, 180)))
    # Game-specific observation values computed from the flat state, per player: (name, size).
    extras: tuple[tuple[str, int], ...] = ()
    # Sign of each player's forward-progress reward (+1 towards +x); 0 for no forward term.
    directions: tuple[float, float] = (1.0, -1.0)

    def __init__(self, episode_limit: int = 500):
        self.episode_limit = int(episode_limit)
        self._arena = self.arena_class(timestep=self.timestep)
        self._attach_props()
        self.players = tuple(self.player_class(i) for i in range(2))
        for player, (pos, euler) in zip(self.players, self.start_poses):
            frame = self._arena.add_free_entity(player)
            frame.pos, frame.euler = pos, euler
        self.set_timesteps(control_timestep=self.n_sub_steps * self.timestep,
                           physics_timestep=self.timestep)
        self.segments = self._observation_segments()
        self.observation_dims = tuple(sum(s.size for s in segs) for segs in self.segments)
        humanoid = self.player_class is entities.Humanoid
        self.stand_height, self.survive_bonus = (1.0, 5.0) if humanoid else (0.28, 1.0)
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

    # ---- scene -------------------------------------------------------------------------------
    def _attach_props(self) -> None:
        """Attach entities that come before the players in model order (the KickAndDefend ball)."""

    @property
    def root_entity(self):
        return self._arena

    @property
    def task_observables(self):
        return self._observables

    def _extra_index(self, name: str) -> Callable[[Layout, int], np.ndarray]:
        names = [n for n, _ in self.extras]
        sizes = [s for _, s in self.extras]
        start = sum(sizes[:names.index(name)])
        size = sizes[names.index(name)]
        per_player = sum(sizes)
        return lambda lay, k: lay.width + k * per_player + start + np.arange(size)

    def bind_batch(self, batch: GameBatch) -> None:
        """Cache game-specific model ids on a new batch."""

    # ---- composer hooks (a batch of one around composer's physics) ---------------------------
    def _own_batch(self, physics) -> GameBatch:
        if self._batch is None or self._batch.datas[0] is not physics.data.ptr:
            self._batch = GameBatch(self, [physics])
        return self._batch

    def initialize_episode(self, physics, random_state):
        self._own_batch(physics).reset([0], [random_state])

    def before_step(self, physics, action, random_state):
        physics.data.ptr.ctrl[:] = action

    def after_step(self, physics, random_state):
        self._own_batch(physics).advance()

    def get_reward_spec(self):
        return specs.Array(shape=(2,), dtype=np.float64, name="reward")

    def get_reward(self, physics):
        batch = self._own_batch(physics)
        return batch.goal[0] + batch.dense[0]

    def should_terminate_episode(self, physics):
        return bool(self._own_batch(physics).done[0])

    def get_discount(self, physics):
        return 0.0 if self.should_terminate_episode(physics) else 1.0

    # ---- layout ------------------------------------------------------------------------------
    def observation_layout(self, k: int) -> dict[str, slice]:
        """Name → slice of each segment of player ``k``'s observation."""
        layout, start = {}, 0
        for seg in self.segments[k]:
            layout[seg.name] = slice(start, start + seg.size)
            start += seg.size
        return layout

    def opponent_segments(self, k: int) -> list[str]:
        """Segments of player ``k``'s observation that describe the opponent's joint positions."""
        return [s.name for s in self.segments[k] if s.opponent]

    def initial_observation(self, k: int) -> np.ndarray:
        """Player ``k``'s observation in the scene's initial configuration (no reset noise)."""
        scratch = self.compile()
        mujoco.mj_forward(scratch.model.ptr, scratch.data.ptr)
        fidelity.update_contact_forces(scratch.model.ptr, scratch.data.ptr)
        batch = GameBatch(self, [scratch])
        batch._record(0)
        batch.radius[:] = self.initial_radius(batch)
        self.fill_extras(batch)
        return batch.observations()[k][0]

    # ---- the rules (vectorised over a batch) -------------------------------------------------
    def place(self, batch: GameBatch, i: int, qpos, qvel, random_state) -> None:
        """Game placement on top of the scene reset (edits ``qpos``/``qvel`` in place)."""

    def initial_radius(self, batch: GameBatch) -> float:
        return 0.0

    def start_episode(self, batch: GameBatch, i: int) -> None:
        """Per-episode bookkeeping of scene ``i`` after its reset state is set."""

    def track_contacts(self, batch: GameBatch) -> None:
        """Update ``batch.touched`` from the scenes' contacts (games that need it)."""

    def fill_extras(self, batch: GameBatch) -> None:
        """Write the :attr:`extras` of every scene into ``batch.extras``."""

    def forward_rewards(self, batch: GameBatch) -> np.ndarray:
        """(n, 2) forward progress of each centre of mass along the player's direction."""
        delta = (batch.com_x() - batch.com_before) * batch.direction
        if self.player_class is entities.Humanoid:
            return 0.25 * delta / self.timestep
        return delta / (self.n_sub_steps * self.timestep)

    def standing(self, batch: GameBatch, floor_height: float = 0.0) -> np.ndarray:
        return batch.root()[:, :, 2] - floor_height >= self.stand_height

    def survive(self, batch: GameBatch) -> np.ndarray:
        return np.where(self.standing(batch), self.survive_bonus, -self.survive_bonus)

    def dense_rewards(self, batch: GameBatch) -> np.ndarray:
        raise NotImplementedError

    def decide(self, batch: GameBatch) -> None:
        """End the episodes whose outcome is decided (``batch.finish`` / ``batch.win``)."""
        raise NotImplementedError

    def _observation_segments(self) -> tuple[tuple[Segment, ...], tuple[Segment, ...]]:
        raise NotImplementedError


def _runner_segments(player_class) -> tuple[Segment, ...]:
    """Observation of YSNP and Run to Goal (and the first part of Sumo's)."""
    if player_class is entities.Humanoid:
        return (_own("qpos", 24), _own("qvel", 23), _own("cinert", 130), _own("cvel", 78),
                _own("qfrc_actuator", 23), _own("cfrc_ext", 78), _other_qpos(24))
    return _own("qpos", 15), _own("qvel", 14), _own("cfrc_ext", 78), _other_qpos(15)


class _RunnerGame(BansalGame):
    """Shared parts of You Shall Not Pass and Run to Goal: runners heading for x = ±4."""

    goals = np.array([4.0, -4.0])

    def _observation_segments(self):
        segs = _runner_segments(self.player_class)
        return segs, segs

    def runner_rewards(self, batch: GameBatch) -> np.ndarray:
        root = batch.root()
        return (self.forward_rewards(batch) - batch.costs() + self.survive(batch)
                - np.abs(root[:, :, 0] - self.goals))

    def past_goal(self, batch: GameBatch) -> np.ndarray:
        """(n, 2) whether each player's centre of mass is beyond its goal line."""
        return batch.com_x() * np.sign(self.goals) > np.abs(self.goals)


class YouShallNotPass(_RunnerGame):
    """The runner (1) must cross x = -4; the blocker (0) wins if it falls or time runs out."""

    name = "you_shall_not_pass"
    groups = ("blocker", "runner")
    directions = (0.0, -1.0)
    fall_height = 0.3

    def dense_rewards(self, batch):
        rewards = self.runner_rewards(batch)
        root = batch.root()
        scored = self.past_goal(batch)[:, 1]
        rewards[:, 0] = (-batch.costs()[:, 0] + self.survive(batch)[:, 0]
                         + np.where(scored, 0.0, np.abs(root[:, 1, 0] - self.goals[1])))
        return rewards

    def decide(self, batch):
        root_z = batch.root()[:, :, 2]
        batch.win(self.past_goal(batch)[:, 1], 1)
        blocker_goal = np.where(root_z[:, 0] > self.fall_height, GOAL_REWARD, 0.0)
        batch.finish(root_z[:, 1] <= self.fall_height, 0,
                     np.stack([blocker_goal, np.full(len(batch), -GOAL_REWARD)], 1))
        batch.finish(batch.steps >= self.episode_limit, 0, (0.0, -GOAL_REWARD))


class RunToGoalHumans(_RunnerGame):
    """Both humanoids race to the opposite goal line; the one that alone gets there wins."""

    name = "run_to_goal_humans"
    groups = ("player_0", "player_1")
    fall_height = 0.8

    def dense_rewards(self, batch):
        return self.runner_rewards(batch)

    def decide(self, batch):
        arrived = self.past_goal(batch)
        batch.win(arrived[:, 0] & ~arrived[:, 1], 0)
        batch.win(arrived[:, 1] & ~arrived[:, 0], 1)
        both_fallen = (batch.root()[:, :, 2] < self.fall_height).all(1)
        batch.finish(arrived.all(1) | both_fallen | (batch.steps >= self.episode_limit),
                     -1, (0.0, 0.0))


class RunToGoalAnts(RunToGoalHumans):
    """Run to Goal with ants (their scene steps physics at 0.01 s)."""

    name = "run_to_goal_ants"
    player_class = entities.Ant
    timestep = 0.01
    fall_height = 0.28
    start_poses = (((-1, 0, 0.75), (0, 0, 0)), ((1, 0, 0.75), (0, 0, 180)))


class KickAndDefend(BansalGame):
    """The kicker (0) must put the ball past x = 4 with |y| ≤ 3; the keeper (1) defends."""

    name = "kick_and_defend"
    groups = ("kicker", "keeper")
    arena_class = entities.FootballField
    start_poses = (((-3, 0, 1.5), (0, 0, 0)), ((3, 0, 1.5), (0, 0, 180)))
    extras = (("other_rel_xy", 2), ("ball", 6))
    directions = (1.0, 0.0)  # the kicker's sign is set per episode, towards the ball
    target_x, target_y = 4.0, 3.0

    def _attach_props(self):
        self.ball = entities.Ball()
        frame = self._arena.attach(self.ball)
        frame.pos = (0, 0, 0.2)
        frame.add("joint", name="ball", type="free", armature=0, damping=0.001, limited=False)

    def _observation_segments(self):
        def qpos_without_xy(player):
            return lambda lay, k: lay.field_index("qpos", player(k))[2:]

        segs = (Segment("own_qpos", 22, qpos_without_xy(lambda k: k)), _own("qvel", 23),
                _own("cinert", 130), _own("cvel", 78), _own("qfrc_actuator", 23),
                _own("cfrc_ext", 78),
                Segment("other_rel_xy", 2, self._extra_index("other_rel_xy"), opponent=True),
                Segment("other_qpos", 22, qpos_without_xy(lambda k: 1 - k), opponent=True),
                Segment("ball", 6, self._extra_index("ball")))
        return segs, segs

    def bind_batch(self, batch):
        batch.ball_geom = int(batch.physics[0].bind(self.ball.geom).element_id)
        batch.keeper_geom = batch.layout.geom_owner == 1
        qpos, qvel = batch.layout.offsets["qpos"].start, batch.layout.offsets["qvel"].start
        batch.ball_qpos = np.arange(qpos, qpos + 3)
        batch.ball_qvel = np.arange(qvel, qvel + 3)

    def place(self, batch, i, qpos, qvel, random_state):
        for k, (low, high) in enumerate(((-3.5, -0.5), (1.6, 3.5))):
            start = batch.layout.players[k].qpos.start
            qpos[start] = random_state.uniform(low, high)
            qpos[start + 1] = random_state.uniform(-2, 2)
        qpos[0:3] = random_state.uniform(-2, 1), random_state.uniform(-4, 4), 0.35
        if qvel[0] < 0:
            qvel[0:3] = 0.1

    def start_episode(self, batch, i):
        kicker_x = batch.datas[i].qpos[batch.layout.players[0].qpos.start]
        batch.direction[i, 0] = -1.0 if kicker_x > batch.datas[i].qpos[0] else 1.0

    def track_contacts(self, batch):
        for i in np.flatnonzero(~batch.touched):
            pairs, _ = batch.contacts(i)
            with_ball = pairs[(pairs == batch.ball_geom).any(1)]
            batch.touched[i] = bool(batch.keeper_geom[with_ball].any())

    def fill_extras(self, batch):
        ball = batch.flat[:, batch.ball_qpos]
        root = batch.root()
        extras = batch.extras.reshape(len(batch), 2, 8)
        for k in range(2):
            extras[:, k, 0:2] = root[:, 1 - k, :2] - root[:, k, :2]
            extras[:, k, 2:4] = ball[:, :2] - root[:, k, :2]
            extras[:, k, 4] = ball[:, 2]
            extras[:, k, 5] = self.target_x - ball[:, 0]
            extras[:, k, 6] = self.target_y - ball[:, 1]
            extras[:, k, 7] = -self.target_y - ball[:, 1]

    def dense_rewards(self, batch):
        ball = batch.flat[:, batch.ball_qpos]
        root, costs = batch.root(), batch.costs()
        in_play = ball[:, 0] <= self.target_x
        to_target = np.where(in_play, np.abs(ball[:, 0] - self.target_x), 0.0)
        kicker = (self.forward_rewards(batch)[:, 0] - costs[:, 0] + self.survive(batch)[:, 0]
                  - np.hypot(*(root[:, 0, :2] - ball[:, :2]).T) - to_target)
        keeper = root[:, 1]
        guarding = (keeper[:, 2] >= 1.0) & (keeper[:, 0] <= 4.05) & (np.abs(keeper[:, 1]) <= 3)
        keeper_reward = -costs[:, 1] + np.where(guarding, 5.0, -5.0) + to_target
        return np.stack([kicker, keeper_reward], axis=1)

    def decide(self, batch):
        ball = batch.flat[:, batch.ball_qpos]
        ball_v = batch.flat[:, batch.ball_qvel]
        root = batch.root()
        bonus = 0.5 * GOAL_REWARD * (batch.touched.astype(float) + (root[:, 1, 2] > 0.8))
        keeper_wins = np.stack([np.full(len(batch), -GOAL_REWARD), GOAL_REWARD + bonus], 1)
        crossed = ball[:, 0] > self.target_x
        batch.win(crossed & (np.abs(ball[:, 1]) <= self.target_y), 0)
        batch.finish(crossed, 1, keeper_wins)
        batch.finish((ball_v[:, 0] < 0) & (np.linalg.norm(ball_v, axis=1) > 1.0), 1,
                     keeper_wins)
        batch.finish(np.abs(root[:, 1, 0] - self.target_x) > 2.5, -1, (0.0, -GOAL_REWARD))
        both_down = (root[:, 0, 2] < 0.8) & (root[:, 1, 2] <= 0.5)
        batch.finish(both_down | (batch.steps >= self.episode_limit), 1, keeper_wins)


class SumoHumans(BansalGame):
    """Push the other player off the ring or make it fall.

    Args:
        auto_contact: take the players as having touched from the start (the paper's variant:
            falling or leaving the ring loses even without contact). With ``False``, a fall or
            exit before any contact is a tie, as in Bansal et al.
    """

    name = "sumo_humans"
    groups = ("player_0", "player_1")
    arena_class = entities.SumoArena
    start_poses = (((-2, 0, 2.5), (0, 0, 0)), ((2, 0, 2.5), (0, 0, 180)))
    extras = (("other_rel_xy", 2), ("torso_xmat", 9), ("arena", 4))
    radius_range = (1.5, 3.5)
    fall_margin = 0.5

    def __init__(self, episode_limit: int = 500, auto_contact: bool = True):
        self.auto_contact = bool(auto_contact)
        super().__init__(episode_limit=episode_limit)

    def _observation_segments(self):
        segs = _runner_segments(self.player_class) + (
            Segment("other_rel_xy", 2, self._extra_index("other_rel_xy"), opponent=True),
            Segment("torso_xmat", 9, self._extra_index("torso_xmat")),
            Segment("arena", 4, self._extra_index("arena")))
        return segs, segs

    def bind_batch(self, batch):
        batch.ring = int(batch.physics[0].bind(self._arena.ring).element_id)

    def initial_radius(self, batch):
        return float(batch.models[0].geom_size[batch.ring, 0])

    def place(self, batch, i, qpos, qvel, random_state):
        low, high = self.radius_range
        r = float(random_state.uniform(low, high))
        batch.radius[i] = r
        batch.models[i].geom_size[batch.ring, 0] = r
        gap = 0.3 + low / 2
        for k, (x_low, x_high) in enumerate(((-r + gap, -0.3), (0.3, r - gap))):
            x = random_state.uniform(x_low, x_high)
            y_lim = np.sqrt(r ** 2 - x ** 2)
            start = batch.layout.players[k].qpos.start
            qpos[start] = x
            qpos[start + 1] = random_state.uniform(-y_lim + gap, y_lim - gap)

    def start_episode(self, batch, i):
        batch.touched[i] = self.auto_contact

    def track_contacts(self, batch):
        for i in np.flatnonzero(~batch.touched):
            batch.touched[i] = batch.players_touching(i)

    def fill_extras(self, batch):
        root = batch.root()
        dist = np.hypot(root[:, :, 0], root[:, :, 1])
        r = batch.radius
        extras = batch.extras.reshape(len(batch), 2, 15)
        for k in range(2):
            extras[:, k, 0:2] = root[:, 1 - k, :2] - root[:, k, :2]
            extras[:, k, 2:11] = batch.flat[:, batch.layout.torso_xmat[k]]
            extras[:, k, 11] = r
            extras[:, k, 12] = r - dist[:, k]
            extras[:, k, 13] = r - dist[:, 1 - k]
            extras[:, k, 14] = self.episode_limit - batch.steps

    def dense_rewards(self, batch):
        root = batch.root()
        standing = self.standing(batch, floor_height=entities.SumoArena.height)
        return (-np.hypot(root[:, :, 0], root[:, :, 1]) - batch.costs()
                + np.where(standing, 5.0, -5.0))

    def decide(self, batch):
        root = batch.root()
        fallen = root[:, :, 2] <= entities.SumoArena.height + self.fall_margin
        outside = np.hypot(root[:, :, 0], root[:, :, 1]) > batch.radius[:, None]
        for lost in (fallen, outside):  # a fall is judged before a ring exit
            if not lost.any():
                continue
            batch.finish(lost.all(1), -1, (-GOAL_REWARD, -GOAL_REWARD))
            for loser in (0, 1):
                alone = lost[:, loser] & ~lost[:, 1 - loser]
                goal = np.zeros((len(batch), 2))
                goal[:, loser] = -GOAL_REWARD
                goal[:, 1 - loser] = np.where(batch.touched, GOAL_REWARD, 0.0)
                batch.finish(alone, np.where(batch.touched, 1 - loser, -1), goal)
        batch.finish(batch.steps >= self.episode_limit, -1, (-GOAL_REWARD, -GOAL_REWARD))


class SumoAnts(SumoHumans):
    """Sumo with ants (ring radius 2.5–4.5, fall below 0.3 above the ring)."""

    name = "sumo_ants"
    player_class = entities.Ant
    start_poses = (((-1, 0, 2.5), (0, 0, 180)), ((1, 0, 2.5), (0, 0, 180)))
    radius_range = (2.5, 4.5)
    fall_margin = 0.3


GAMES: dict[str, type[BansalGame]] = {
    game.name: game
    for game in (KickAndDefend, YouShallNotPass, SumoHumans, SumoAnts, RunToGoalHumans,
                 RunToGoalAnts)
}
