"""The batch engine: a batch of scenes of one game on a physics backend, judged together.

After every physics call the backend's ``(nsim, …)`` arrays are copied into the state matrix
(:mod:`torchrl_adv.envs.layout`), and the game's rules — rewards, outcome, observations — are
computed for every scene at once in a few array operations, where the backend's arrays live:
NumPy on the host for the CPU backends, torch tensors on the warp backend's device (the same
rule code, :mod:`torchrl_adv.envs.arrays`). Only resets draw on the host: each scene's noise and
placement come from its own ``RandomState`` (the same random streams on every backend), and the
small placement arrays go to the backend in one call.

Outcome convention: ``winner`` is the winning player's index (0 or 1), or -1 for a tie / no winner.
"""

from __future__ import annotations

import typing
import warnings

import numpy as np

from torchrl_adv.envs import arrays
from torchrl_adv.envs.backends import PhysicsBackend
from torchrl_adv.envs.layout import RAW_FIELD_NAMES, Layout

if typing.TYPE_CHECKING:
    from torchrl_adv.envs.task import BansalGame


class Outcome(typing.NamedTuple):
    """A rule that ends the episodes of the scenes where ``mask`` holds.

    ``winner`` is the winning player (0 / 1, -1 for none), ``goal`` the two players' goal
    rewards; both may be per-scene arrays (of the batch's namespace) or constants. A game lists
    its outcomes in precedence order: a scene's episode ends with the first outcome that holds
    for it.
    """

    name: str
    mask: typing.Any  # (n,) bool, an array of the batch's namespace
    winner: typing.Any
    goal: typing.Any


class GameBatch:
    """Several scenes of one game on a physics backend, stepped and judged together.

    Holds the episode bookkeeping of every scene as arrays (one row per scene): ``steps``,
    ``done``, ``winner``, ``invalid``, ``goal`` and ``dense`` (n × 2). What the game itself keeps
    is in ``ids`` (model ids, from :meth:`BansalGame.model_ids`) and ``state`` (per-scene
    values, from :meth:`BansalGame.new_state`). Every array is of the namespace ``xp`` of the
    backend's bound fields (:func:`~torchrl_adv.envs.arrays.namespace`): NumPy, or torch on the
    warp backend's device; the state matrix is float64 in both.

    Args:
        game: the game.
        backend: the physics of the scenes.
    """

    def __init__(self, game: BansalGame, backend: PhysicsBackend):
        self.game, self.backend = game, backend
        self.layout = Layout(game.players, game.extras, backend.scene)
        n = backend.nsim
        self.fields = backend.bind(RAW_FIELD_NAMES)
        self.xp = xp = arrays.namespace(self.fields["qpos"])
        # The observation source: the state matrix, then each player's extras.
        layout = self.layout
        self.source = xp.zeros((n, layout.width + layout.extras_width))
        self.flat = self.source[:, :layout.width]
        self.extras = self.source[:, layout.width:].reshape(n, 2, layout.extras_width // 2)
        self.steps = xp.zeros(n, np.int64)
        self.done = xp.zeros(n, bool)
        self.invalid = xp.zeros(n, bool)
        self.winner = xp.full(n, -1)
        self.goal, self.dense = xp.zeros((n, 2)), xp.zeros((n, 2))
        self.com_before = xp.zeros((n, 2))
        self.bad_states = xp.zeros(n, np.int64)
        # Both observations in one gather: (2, dim) columns of the observation source, and the
        # runs of observation positions that hold contact forces (clipped to [-1, 1]).
        gather = np.stack([layout.gather(game.segments[k], k) for k in range(2)])
        cfrc = layout.offsets["cfrc_ext"]
        self.clipped = tuple(_runs(np.flatnonzero((g >= cfrc.start) & (g < cfrc.stop)))
                             for g in gather)
        # The columns the rules gather, where the arrays are.
        self.gather, self._root, self._com_x, self._ctrl, self._cfrc, self._torso_xmat = (
            xp.asarray(columns) for columns in (gather, layout.root, layout.com_x, layout.ctrl,
                                                layout.cfrc, layout.torso_xmat))
        self._costs = None  # costs() of the recorded state, once computed
        self.ids = game.model_ids(backend.scene, self.layout)
        self.state = game.new_state(self)

    def __len__(self) -> int:
        return self.backend.nsim

    def record(self, ids=None) -> None:
        """Copy the backend's fields of the scenes ``ids`` (all by default) into the state."""
        n = len(self)
        self._costs = None
        if ids is None:
            self.xp.concatenate([self.fields[name].reshape(n, -1) for name in RAW_FIELD_NAMES],
                                axis=1, out=self.flat)
        else:
            self.flat[ids] = self.xp.concatenate(
                [self.fields[name][ids].reshape(len(ids), -1) for name in RAW_FIELD_NAMES],
                axis=1, dtype=float)

    # ---- episodes ----------------------------------------------------------------------------
    def reset(self, ids, random_states) -> None:
        """New episodes in the scenes ``ids``, each drawn from its own ``RandomState``.

        Scene reset noise (the game's ``qpos_noise`` / ``qvel_noise``), then the game's placement,
        then one backend call that sets the states and computes the derived quantities. The
        draws and the placement are NumPy on the host (``ids`` too, for :meth:`BansalGame.place`);
        the bookkeeping and :meth:`BansalGame.start_episodes` take the ids where the arrays are.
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
        rows = self.xp.asarray(ids)
        if len(ids):
            game.place(self, ids, qpos, qvel, random_states)
            self.backend.set_state(ids, qpos, qvel)
            self.record(rows)
        self.steps[rows], self.done[rows], self.invalid[rows] = 0, False, False
        self.winner[rows] = -1
        self.goal[rows], self.dense[rows] = 0.0, 0.0
        self.bad_states[rows] = self.backend.bad_state_counts()[rows]
        game.start_episodes(self, rows)
        self.com_before[:] = self.com_x()
        game.fill_extras(self)

    def step(self, controls) -> None:
        """One control step of every scene with ``controls`` (n × nu, an array of the batch's
        namespace), then judge them all."""
        self.backend.step(controls, self.game.n_sub_steps)
        self.advance()

    def advance(self) -> None:
        """After the physics moved: state, rules, rewards and outcome."""
        xp = self.xp
        self.com_before[:] = self.com_x()
        self.record()
        # MuJoCo silently resets the data when it meets a bad state inside a substep.
        unstable = self.backend.bad_state_counts() != self.bad_states
        self.steps += 1
        self.game.track_contacts(self)
        unstable |= ~xp.isfinite(self.flat).all(1)
        any_unstable = bool(unstable.any())
        if any_unstable:
            self.flat[unstable] = xp.nan_to_num(self.flat[unstable], nan=0.0, posinf=0.0,
                                                neginf=0.0)
            self._costs = None
        self.game.fill_extras(self)
        self.goal[:] = 0.0
        self.dense[:] = self.game.dense_rewards(self)
        for outcome in self.game.outcomes(self):
            self.finish(outcome.mask, outcome.winner, outcome.goal)
        if any_unstable:
            for i in xp.flatnonzero(unstable).tolist():
                warnings.warn(f"{self.game.name}: the physics became non-finite or unstable at "
                              f"step {int(self.steps[i])}; the episode ends with no winner.",
                              RuntimeWarning, stacklevel=2)
            self.done[unstable], self.invalid[unstable], self.winner[unstable] = True, True, -1
            self.goal[unstable], self.dense[unstable] = 0.0, 0.0

    def finish(self, mask, winner, goal) -> None:
        """End the still-running episodes selected by ``mask`` with ``winner`` and ``goal``
        (selections, with no test of whether any is selected: no device sync)."""
        mask = mask & ~self.done
        self.done |= mask
        self.winner[:] = self.xp.where(mask, winner, self.winner)
        self.goal[:] = self.xp.where(mask[:, None], goal, self.goal)

    # ---- views for the rules -----------------------------------------------------------------
    def root(self):
        """(n, 2, 3) root position of each player."""
        return self.xp.take(self.flat, self._root, axis=1)

    def com_x(self):
        """(n, 2) x of each player's centre of mass (subtree of its torso)."""
        return self.xp.take(self.flat, self._com_x, axis=1)

    def torso_xmat(self):
        """(n, 2, 9) orientation matrix of each player's torso (row-major)."""
        return self.xp.take(self.flat, self._torso_xmat, axis=1)

    def costs(self):
        """(n, 2) control cost plus contact cost of each player (terms of its entity class);
        computed once per recorded state (read only)."""
        if self._costs is None:
            ctrl = self.xp.take(self.flat, self._ctrl, axis=1)
            cfrc = self.xp.take(self.flat, self._cfrc, axis=1)
            self._costs = self.xp.stack([player.costs(ctrl[:, k], cfrc[:, k])
                                         for k, player in enumerate(self.game.players)], axis=1)
            if isinstance(self._costs, np.ndarray):  # (torch has no read-only tensors)
                self._costs.flags.writeable = False
        return self._costs

    # ---- observations ------------------------------------------------------------------------
    def observations(self):
        """Both players' observations for the current state, ``(2, n, dim)`` float32; contact
        forces clipped to [-1, 1]. Each player's ``(n, dim)`` block is column-major, the
        layout NumPy gives a gather of columns: the policies' matrix products have always
        seen it (a row-major input changes their last bits)."""
        xp = self.xp
        n, dim = len(self), self.gather.shape[1]
        columns = xp.empty((2, dim, n), np.float32)  # (player, observation entry, game)
        xp.permute_dims(columns, (2, 0, 1))[...] = xp.take(self.source, self.gather, axis=1)
        # Clipping after the cast gives the same numbers: rounding to float32 is monotonic
        # and keeps ±1 exact.
        for k, runs in enumerate(self.clipped):
            for run in runs:
                columns[k, run] = xp.clip(columns[k, run], -1.0, 1.0)
        return xp.permute_dims(columns, (0, 2, 1))


def _runs(positions: np.ndarray) -> tuple[slice, ...]:
    """The sorted ``positions`` as slices of consecutive values."""
    if not positions.size:
        return ()
    breaks = np.flatnonzero(np.diff(positions) != 1) + 1
    return tuple(slice(int(run[0]), int(run[-1]) + 1) for run in np.split(positions, breaks))
