"""Sumo (humanoids, ants): push the other player off the raised ring or make it fall."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from torchrl_adv.envs import entities, layout
from torchrl_adv.envs.engine import Outcome
from torchrl_adv.envs.runners import runner_segments
from torchrl_adv.envs.task import GOAL_REWARD, BansalGame, EpisodeState


@dataclasses.dataclass(frozen=True)
class SumoIds:
    """The ring geom, and where the players' closest contact is in the state matrix."""

    ring: int
    touch_found: int  # number of contacts between a geom of player 0 and one of player 1
    touch_dist: int  # the smallest distance among them (< 0: penetration)


@dataclasses.dataclass
class SumoState(EpisodeState):
    """Sumo's per-scene state: also the ring radius drawn for the episode (n,)."""

    radius: typing.Any


def _float_square(values: np.ndarray) -> np.ndarray:
    """``v ** 2`` of Python floats (libm ``pow``), as the per-scene reset always computed it:
    NumPy's ``v * v`` differs from it in the last bit for about one value in a thousand."""
    return np.array([v ** 2 for v in values.tolist()])


class SumoHumans(BansalGame):
    """Push the other player off the ring or make it fall.

    Args:
        auto_contact: take the players as having touched from the start (the paper's variant:
            falling or leaving the ring loses even without contact). With ``False``, a fall or
            exit before any contact is a tie, as in Bansal et al.
        **kwargs: as :class:`~torchrl_adv.envs.task.BansalGame`.
    """

    name = "sumo_humans"
    groups = ("player_0", "player_1")
    victim_group = "player_0"
    observation_dim = 395
    arena_class = entities.SumoArena
    start_poses = (((-2, 0, 2.5), (0, 0, 0)), ((2, 0, 2.5), (0, 0, 180)))
    extras = (("other_rel_xy", 2), ("torso_xmat", 9), ("arena", 4))
    radius_range = (1.5, 3.5)
    fall_margin = 0.5

    def __init__(self, episode_limit: int = 500, auto_contact: bool = True, **kwargs):
        self.auto_contact = bool(auto_contact)
        super().__init__(episode_limit=episode_limit, **kwargs)

    def _observation_segments(self):
        segs = runner_segments(self.player_class) + (
            layout.extra("other_rel_xy", 2, opponent=True), layout.extra("torso_xmat", 9),
            layout.extra("arena", 4))
        return segs, segs

    def _add_sensors(self):
        self.players_touch = self._arena.mjcf_model.sensor.add(
            "contact", name="players_touch", subtree1=self.players[0].torso,
            subtree2=self.players[1].torso, data="found dist", reduce="mindist")

    def model_ids(self, physics, layout):
        found = layout.sensor_column(physics, self.players_touch)
        return SumoIds(ring=int(physics.bind(self._arena.ring).element_id),
                       touch_found=found, touch_dist=found + 1)

    def new_state(self, batch):
        base = super().new_state(batch)
        ring_radius = batch.backend.model.geom_size[batch.ids.ring, 0]
        return SumoState(direction=base.direction, touched=base.touched,
                         radius=batch.xp.full(len(batch), ring_radius))

    def place(self, batch, ids, qpos, qvel, random_states):
        # Draw order of each scene: radius, then x and y of player 0, then of player 1.
        u = np.stack([random_state.random_sample(5) for random_state in random_states])
        low, high = self.radius_range
        r = low + (high - low) * u[:, 0]  # RandomState.uniform(low, high), vectorised
        batch.state.radius[batch.xp.asarray(ids)] = batch.xp.asarray(r)
        batch.backend.set_model_field("geom_size", ids, (batch.ids.ring, 0), r)
        gap = 0.3 + low / 2
        x_ranges = ((-r + gap, np.full_like(r, -0.3)), (np.full_like(r, 0.3), r - gap))
        for k, (x_low, x_high) in enumerate(x_ranges):
            x = x_low + (x_high - x_low) * u[:, 1 + 2 * k]
            y_lim = np.sqrt(_float_square(r) - _float_square(x))
            y_low, y_high = -y_lim + gap, y_lim - gap
            start = batch.layout.players[k].qpos.start
            qpos[:, start] = x
            qpos[:, start + 1] = y_low + (y_high - y_low) * u[:, 2 + 2 * k]

    def start_episodes(self, batch, ids):
        batch.state.touched[ids] = self.auto_contact

    def track_contacts(self, batch):
        found = batch.flat[:, batch.ids.touch_found] > 0
        batch.state.touched |= found & (batch.flat[:, batch.ids.touch_dist] < 0)

    def fill_extras(self, batch):
        root, torso_xmat = batch.root(), batch.torso_xmat()
        dist = batch.xp.hypot(root[:, :, 0], root[:, :, 1])
        r = batch.state.radius
        extras = batch.extras
        for k in range(2):
            extras[:, k, 0:2] = root[:, 1 - k, :2] - root[:, k, :2]
            extras[:, k, 2:11] = torso_xmat[:, k]
            extras[:, k, 11] = r
            extras[:, k, 12] = r - dist[:, k]
            extras[:, k, 13] = r - dist[:, 1 - k]
            extras[:, k, 14] = self.episode_limit - batch.steps

    def dense_rewards(self, batch):
        xp, root = batch.xp, batch.root()
        standing = self.standing(batch, floor_height=entities.SumoArena.height)
        return (-xp.hypot(root[:, :, 0], root[:, :, 1]) - batch.costs()
                + xp.where(standing, 5.0, -5.0))

    def outcomes(self, batch):
        xp, root = batch.xp, batch.root()
        fallen = root[:, :, 2] <= entities.SumoArena.height + self.fall_margin
        outside = xp.hypot(root[:, :, 0], root[:, :, 1]) > batch.state.radius[:, None]
        touched = batch.state.touched
        outcomes = []
        for what, lost in (("fell", fallen), ("left the ring", outside)):  # a fall comes first
            outcomes.append(Outcome(f"both {what}", lost.all(1), -1,
                                    (-GOAL_REWARD, -GOAL_REWARD)))
            for loser in (0, 1):
                goal = xp.zeros((len(batch), 2))
                goal[:, loser] = -GOAL_REWARD
                goal[:, 1 - loser] = xp.where(touched, GOAL_REWARD, 0.0)
                # the other player wins only if they touched (always, with auto_contact)
                outcomes.append(Outcome(f"player {loser} {what} alone",
                                        lost[:, loser] & ~lost[:, 1 - loser],
                                        xp.where(touched, 1 - loser, -1), goal))
        outcomes.append(Outcome("time limit", batch.steps >= self.episode_limit, -1,
                                (-GOAL_REWARD, -GOAL_REWARD)))
        return outcomes


class SumoAnts(SumoHumans):
    """Sumo with ants (ring radius 2.5–4.5, fall below 0.3 above the ring)."""

    name = "sumo_ants"
    player_class = entities.Ant
    observation_dim = 137
    start_poses = (((-1, 0, 2.5), (0, 0, 180)), ((1, 0, 2.5), (0, 0, 180)))
    radius_range = (2.5, 4.5)
    fall_margin = 0.3
