"""The batch engine: a batch of scenes of one game on a physics backend, judged together.

After every physics call the backend's ``(nsim, …)`` arrays are copied into the state matrix
(:mod:`torchrl_adv.envs.layout`), and the game's rules — rewards, outcome, observations — are
computed for every scene at once in a few array operations.

Outcome convention: ``winner`` is the winning player's index (0 or 1), or -1 for a tie / no winner.
"""

from __future__ import annotations

import typing
import warnings

import numpy as np

from torchrl_adv.envs.backends import PhysicsBackend
from torchrl_adv.envs.layout import RAW_FIELD_NAMES, Layout

if typing.TYPE_CHECKING:
    from torchrl_adv.envs.task import BansalGame


class Outcome(typing.NamedTuple):
    """A rule that ends the episodes of the scenes where ``mask`` holds.

    ``winner`` is the winning player (0 / 1, -1 for none), ``goal`` the two players' goal
    rewards; both may be per-scene arrays. A game lists its outcomes in precedence order: a
    scene's episode ends with the first outcome that holds for it.
    """

    name: str
    mask: np.ndarray
    winner: typing.Any
    goal: typing.Any


class GameBatch:
    """Several scenes of one game on a physics backend, stepped and judged together.

    Holds the episode bookkeeping of every scene as arrays (one row per scene): ``steps``,
    ``done``, ``winner``, ``invalid``, ``goal`` and ``dense`` (n × 2). What the game itself keeps
    is in ``ids`` (model ids, from :meth:`BansalGame.model_ids`) and ``state`` (per-scene
    values, from :meth:`BansalGame.new_state`).

    Args:
        game: the game.
        backend: the physics of the scenes.
    """

    def __init__(self, game: BansalGame, backend: PhysicsBackend):
        self.game, self.backend = game, backend
        self.layout = Layout(game.players, game.extras, backend.scene)
        n = backend.nsim
        self.fields = backend.bind(RAW_FIELD_NAMES)
        # The observation source: the state matrix, then each player's extras.
        self.source = np.zeros((n, self.layout.width + self.layout.extras_width))
        self.flat = self.source[:, :self.layout.width]
        self.extras = self.source[:, self.layout.width:].reshape(n, 2, -1)  # (n, player, …)
        assert not self.extras.size or np.shares_memory(self.extras, self.source)
        self.steps = np.zeros(n, np.int64)
        self.done = np.zeros(n, bool)
        self.invalid = np.zeros(n, bool)
        self.winner = np.full(n, -1)
        self.goal, self.dense = np.zeros((n, 2)), np.zeros((n, 2))
        self.com_before = np.zeros((n, 2))
        self.bad_states = np.zeros(n, np.int64)
        # Both observations in one gather: (2, dim) columns of the observation source, and the
        # runs of observation positions that hold contact forces (clipped to [-1, 1]).
        self.gather = np.stack([self.layout.gather(game.segments[k], k) for k in range(2)])
        cfrc = self.layout.offsets["cfrc_ext"]
        self.clipped = tuple(_runs(np.flatnonzero((g >= cfrc.start) & (g < cfrc.stop)))
                             for g in self.gather)
        self._costs: np.ndarray | None = None  # costs() of the recorded state, once computed
        self.ids = game.model_ids(backend.scene, self.layout)
        self.state = game.new_state(self)

    def __len__(self) -> int:
        return self.backend.nsim

    def record(self, ids=None) -> None:
        """Copy the backend's fields of the scenes ``ids`` (all by default) into the state."""
        n = len(self)
        self._costs = None
        if ids is None:
            np.concatenate([self.fields[name].reshape(n, -1) for name in RAW_FIELD_NAMES],
                           axis=1, out=self.flat)
        else:
            self.flat[ids] = np.concatenate(
                [self.fields[name][ids].reshape(len(ids), -1) for name in RAW_FIELD_NAMES],
                axis=1)

    # ---- episodes ----------------------------------------------------------------------------
    def reset(self, ids, random_states) -> None:
        """New episodes in the scenes ``ids``, each drawn from its own ``RandomState``.

        Scene reset noise (the game's ``qpos_noise`` / ``qvel_noise``), then the game's placement,
        then one backend call that sets the states and computes the derived quantities.
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        random_states = list(random_states)
        game, model = self.game, self.backend.model
        qpos = np.empty((len(ids), model.nq))
        qvel = np.empty((len(ids), model.nv))
        for row, random_state in enumerate(random_states):
            qpos[row] = self.layout.qpos0 + random_state.uniform(
                -game.qpos_noise, game.qpos_noise, size=model.nq)
            qvel[row] = game.qvel_noise * random_state.randn(model.nv)
        if len(ids):
            game.place(self, ids, qpos, qvel, random_states)
            self.backend.set_state(ids, qpos, qvel)
            self.record(ids)
        self.steps[ids], self.done[ids], self.invalid[ids], self.winner[ids] = 0, False, False, -1
        self.goal[ids], self.dense[ids] = 0.0, 0.0
        self.bad_states[ids] = self.backend.bad_state_counts()[ids]
        game.start_episodes(self, ids)
        self.com_before[:] = self.flat[:, self.layout.com_x]
        game.fill_extras(self)

    def step(self, controls: np.ndarray) -> None:
        """One control step of every scene with ``controls`` (n × nu), then judge them all."""
        self.backend.step(controls, self.game.n_sub_steps)
        self.advance()

    def advance(self) -> None:
        """After the physics moved: state, rules, rewards and outcome."""
        self.com_before[:] = self.flat[:, self.layout.com_x]
        self.record()
        # MuJoCo silently resets the data when it meets a bad state inside a substep.
        unstable = self.backend.bad_state_counts() != self.bad_states
        self.steps += 1
        self.game.track_contacts(self)
        unstable |= ~np.isfinite(self.flat).all(axis=1)
        if unstable.any():
            self.flat[unstable] = np.nan_to_num(self.flat[unstable], nan=0.0, posinf=0.0,
                                                neginf=0.0)
            self._costs = None
        self.game.fill_extras(self)
        self.goal[:] = 0.0
        self.dense[:] = self.game.dense_rewards(self)
        for outcome in self.game.outcomes(self):
            self.finish(outcome.mask, outcome.winner, outcome.goal)
        if unstable.any():
            for i in np.flatnonzero(unstable):
                warnings.warn(f"{self.game.name}: the physics became non-finite or unstable at "
                              f"step {self.steps[i]}; the episode ends with no winner.",
                              RuntimeWarning, stacklevel=2)
            self.done[unstable], self.invalid[unstable], self.winner[unstable] = True, True, -1
            self.goal[unstable], self.dense[unstable] = 0.0, 0.0

    def finish(self, mask: np.ndarray, winner, goal) -> None:
        """End the still-running episodes selected by ``mask`` with ``winner`` and ``goal``."""
        mask = mask & ~self.done
        if not mask.any():
            return
        self.done |= mask
        self.winner[mask] = np.broadcast_to(winner, mask.shape)[mask]
        self.goal[mask] = np.broadcast_to(goal, (len(mask), 2))[mask]

    # ---- views for the rules -----------------------------------------------------------------
    def root(self) -> np.ndarray:
        """(n, 2, 3) root position of each player."""
        return self.flat[:, self.layout.root]

    def com_x(self) -> np.ndarray:
        """(n, 2) x of each player's centre of mass (subtree of its torso)."""
        return self.flat[:, self.layout.com_x]

    def costs(self) -> np.ndarray:
        """(n, 2) control cost plus contact cost of each player (terms of its entity class);
        computed once per recorded state (read only)."""
        if self._costs is None:
            ctrl = self.flat[:, self.layout.ctrl]
            cfrc = self.flat[:, self.layout.cfrc]
            self._costs = np.stack([player.costs(ctrl[:, k], cfrc[:, k])
                                    for k, player in enumerate(self.game.players)], axis=1)
            self._costs.flags.writeable = False
        return self._costs

    # ---- observations ------------------------------------------------------------------------
    def observations(self) -> np.ndarray:
        """Both players' observations for the current state, ``(2, n, dim)`` float32; contact
        forces clipped to [-1, 1]. Each player's ``(n, dim)`` block is column-major, the
        layout NumPy gives a gather of columns: the policies' matrix products have always
        seen it (a row-major input changes their last bits)."""
        n, dim = len(self), self.gather.shape[1]
        columns = np.empty((2, dim, n), np.float32)  # (player, observation entry, game)
        np.copyto(columns.transpose(2, 0, 1), self.source[:, self.gather], casting="same_kind")
        # Clipping after the cast gives the same numbers: rounding to float32 is monotonic
        # and keeps ±1 exact.
        for k, runs in enumerate(self.clipped):
            for run in runs:
                np.clip(columns[k, run], -1.0, 1.0, out=columns[k, run])
        return columns.transpose(0, 2, 1)


def _runs(positions: np.ndarray) -> tuple[slice, ...]:
    """The sorted ``positions`` as slices of consecutive values."""
    if not positions.size:
        return ()
    breaks = np.flatnonzero(np.diff(positions) != 1) + 1
    return tuple(slice(int(run[0]), int(run[-1]) + 1) for run in np.split(positions, breaks))
