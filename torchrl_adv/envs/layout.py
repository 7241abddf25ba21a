"""Where everything lives: the state matrix of a batch of scenes, and each player's observation.

After every physics call the engine copies the MuJoCo fields of :data:`RAW_FIELDS` (the
backend's ``(nsim, …)`` arrays) into one row per scene of a flat state matrix; the rules read
columns of it, and each player's observation is one precomputed gather of columns of the state
matrix followed by the game's extras. A game's list of :class:`Segment` documents its
observation layout and marks the opponent's parts (what masking hides).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from dm_control import mjcf

# MjData fields copied into the state matrix, with their number of rows and width per row;
# sensordata holds the contact sensors of the touch rules.
RAW_FIELDS = (("qpos", "nq", 1), ("qvel", "nv", 1), ("cinert", "nbody", 10),
              ("cvel", "nbody", 6), ("qfrc_actuator", "nv", 1), ("cfrc_ext", "nbody", 6),
              ("subtree_com", "nbody", 3), ("ctrl", "nu", 1), ("xmat", "nbody", 9),
              ("sensordata", "nsensordata", 1))
RAW_FIELD_NAMES = tuple(name for name, _, _ in RAW_FIELDS)


@dataclasses.dataclass(frozen=True)
class Segment:
    """A named piece of a player's observation.

    ``index(layout, k)`` gives the columns of its values in the observation source (the state
    matrix followed by the game's extras); ``opponent`` marks the pieces that describe the
    other player's joint positions (what masking freezes).
    """

    name: str
    size: int
    index: Callable[[Layout, int], np.ndarray]
    opponent: bool = False


class Layout:
    """Where everything lives in a compiled scene and in the state matrix built from it.

    Args:
        players: the game's two player entities.
        extras: the game's per-player extra observation values, ``(name, size)`` each.
        physics: a compiled scene of the game.
    """

    def __init__(self, players: Sequence, extras: Sequence[tuple[str, int]],
                 physics: mjcf.Physics):
        m = physics.model.ptr
        self.players = tuple(p.indices(physics) for p in players)
        self.geom_owner = np.full(m.ngeom, -1)
        for k, idx in enumerate(self.players):
            self.geom_owner[idx.geoms] = k
        self.offsets, start = {}, 0
        for name, count, width in RAW_FIELDS:
            size = getattr(m, count) * width
            self.offsets[name] = slice(start, start + size)
            start += size
        self.width = start
        self.extra_names = tuple(name for name, _ in extras)
        self.extra_sizes = tuple(size for _, size in extras)
        self.extras_width = 2 * sum(self.extra_sizes)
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

    def column(self, field: str, i: int) -> int:
        """Column of entry ``i`` of ``field`` in the state matrix."""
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

    def sensor_column(self, physics: mjcf.Physics, sensor: mjcf.Element) -> int:
        """Column of the (first) value of an MJCF sensor in the state matrix."""
        return self.column("sensordata", int(physics.bind(sensor).adr))

    def extra_index(self, name: str, k: int) -> np.ndarray:
        """Columns of player ``k``'s extra value ``name`` in the observation source."""
        i = self.extra_names.index(name)
        start = self.width + k * sum(self.extra_sizes) + sum(self.extra_sizes[:i])
        return start + np.arange(self.extra_sizes[i])

    def gather(self, segments: Sequence[Segment], k: int) -> np.ndarray:
        """Columns of player ``k``'s whole observation in the observation source."""
        return np.concatenate([seg.index(self, k) for seg in segments])


def own(field: str, size: int) -> Segment:
    """The player's own entries of a MuJoCo field."""
    return Segment(f"own_{field}", size, lambda lay, k: lay.field_index(field, k))


def other_qpos(size: int) -> Segment:
    """Every joint position outside the player's own (the opponent's, and the ball's)."""
    return Segment("other_qpos", size, lambda lay, k: lay.other_qpos_index(k), opponent=True)


def extra(name: str, size: int, opponent: bool = False) -> Segment:
    """A game-computed value (see :attr:`~torchrl_adv.envs.task.BansalGame.extras`)."""
    return Segment(name, size, lambda lay, k: lay.extra_index(name, k), opponent=opponent)
