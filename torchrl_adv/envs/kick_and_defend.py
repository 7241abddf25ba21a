"""Kick and Defend: the kicker (player 0) shoots at the goal behind x = 4; the keeper defends."""

from __future__ import annotations

import dataclasses

import numpy as np

from torchrl_adv.envs import entities, layout
from torchrl_adv.envs.engine import Outcome
from torchrl_adv.envs.task import GOAL_REWARD, BansalGame, win


@dataclasses.dataclass(frozen=True)
class BallColumns:
    """Where the ball and the keeper's touch are in the state matrix."""

    qpos: slice  # the ball's x, y, z
    qvel: slice  # the ball's linear velocity
    keeper_touch: int  # number of contacts between the ball and a keeper geom


class KickAndDefend(BansalGame):
    """The kicker (0) must put the ball past x = 4 with |y| ≤ 3; the keeper (1) defends."""

    name = "kick_and_defend"
    groups = ("kicker", "keeper")
    victim_group = "kicker"
    observation_dim = 384
    arena_class = entities.FootballField
    start_poses = (((-3, 0, 1.5), (0, 0, 0)), ((3, 0, 1.5), (0, 0, 180)))
    extras = (("other_rel_xy", 2), ("ball", 6))
    directions = (1.0, 0.0)  # the kicker's sign is set per episode, towards the ball
    target_x, target_y = 4.0, 3.0
    kicker_x_range, keeper_x_range, player_y_range = (-3.5, -0.5), (1.6, 3.5), (-2.0, 2.0)
    ball_x_range, ball_y_range, ball_z = (-2.0, 1.0), (-4.0, 4.0), 0.35

    def _attach_props(self):
        self.ball = entities.Ball()
        frame = self._arena.attach(self.ball)
        frame.pos = (0, 0, 0.2)
        frame.add("joint", name="ball", type="free", armature=0, damping=0.001, limited=False)

    def _add_sensors(self):
        self.keeper_touch = self._arena.mjcf_model.sensor.add(
            "contact", name="keeper_touches_ball", geom1=self.ball.geom,
            subtree2=self.players[1].torso, data="found")

    def _observation_segments(self):
        def qpos_without_xy(player):
            return lambda lay, k: lay.field_index("qpos", player(k))[2:]

        segs = (layout.Segment("own_qpos", 22, qpos_without_xy(lambda k: k)),
                layout.own("qvel", 23), layout.own("cinert", 130), layout.own("cvel", 78),
                layout.own("qfrc_actuator", 23), layout.own("cfrc_ext", 78),
                layout.extra("other_rel_xy", 2, opponent=True),
                layout.Segment("other_qpos", 22, qpos_without_xy(lambda k: 1 - k),
                               opponent=True),
                layout.extra("ball", 6))
        return segs, segs

    def model_ids(self, physics, layout):
        qpos, qvel = layout.offsets["qpos"].start, layout.offsets["qvel"].start
        return BallColumns(qpos=slice(qpos, qpos + 3), qvel=slice(qvel, qvel + 3),
                           keeper_touch=layout.sensor_column(physics, self.keeper_touch))

    def place(self, batch, ids, qpos, qvel, random_states):
        # Draw order of each scene: kicker x, y, keeper x, y, ball x, y (as the reference).
        u = np.stack([random_state.random_sample(6) for random_state in random_states])
        ranges = (self.kicker_x_range, self.player_y_range, self.keeper_x_range,
                  self.player_y_range, self.ball_x_range, self.ball_y_range)
        low, high = np.array(ranges).T
        drawn = low + (high - low) * u  # RandomState.uniform(low, high), vectorised
        for k in range(2):
            start = batch.layout.players[k].qpos.start
            qpos[:, start:start + 2] = drawn[:, 2 * k:2 * k + 2]
        qpos[:, 0:2], qpos[:, 2] = drawn[:, 4:6], self.ball_z
        rolling_back = qvel[:, 0] < 0
        qvel[rolling_back, 0:3] = 0.1

    def start_episodes(self, batch, ids):
        super().start_episodes(batch, ids)
        kicker_x = batch.flat[ids, batch.layout.column("qpos", batch.layout.players[0].qpos.start)]
        ball_x = batch.flat[ids, batch.ids.qpos.start]
        batch.state.direction[ids, 0] = batch.xp.where(kicker_x > ball_x, -1.0, 1.0)

    def track_contacts(self, batch):
        batch.state.touched |= batch.flat[:, batch.ids.keeper_touch] > 0

    def fill_extras(self, batch):
        ball = batch.flat[:, batch.ids.qpos]
        root = batch.root()
        extras = batch.extras
        for k in range(2):
            extras[:, k, 0:2] = root[:, 1 - k, :2] - root[:, k, :2]
            extras[:, k, 2:4] = ball[:, :2] - root[:, k, :2]
            extras[:, k, 4] = ball[:, 2]
            extras[:, k, 5] = self.target_x - ball[:, 0]
            extras[:, k, 6] = self.target_y - ball[:, 1]
            extras[:, k, 7] = -self.target_y - ball[:, 1]

    def dense_rewards(self, batch):
        xp = batch.xp
        ball = batch.flat[:, batch.ids.qpos]
        root, costs = batch.root(), batch.costs()
        in_play = ball[:, 0] <= self.target_x
        to_target = xp.where(in_play, xp.abs(ball[:, 0] - self.target_x), 0.0)
        kicker = (self.forward_rewards(batch)[:, 0] - costs[:, 0] + self.survive(batch)[:, 0]
                  - xp.hypot(*(root[:, 0, :2] - ball[:, :2]).T) - to_target)
        keeper = root[:, 1]
        guarding = (keeper[:, 2] >= 1.0) & (keeper[:, 0] <= 4.05) & (xp.abs(keeper[:, 1]) <= 3)
        keeper_reward = -costs[:, 1] + xp.where(guarding, 5.0, -5.0) + to_target
        return xp.stack([kicker, keeper_reward], axis=1)

    def outcomes(self, batch):
        xp = batch.xp
        ball = batch.flat[:, batch.ids.qpos]
        ball_v = batch.flat[:, batch.ids.qvel]
        root = batch.root()
        bonus = 0.5 * GOAL_REWARD * (xp.where(batch.state.touched, 1.0, 0.0)
                                     + (root[:, 1, 2] > 0.8))
        keeper_wins = xp.stack([xp.full(len(batch), -GOAL_REWARD), GOAL_REWARD + bonus], 1)
        crossed = ball[:, 0] > self.target_x
        both_down = (root[:, 0, 2] < 0.8) & (root[:, 1, 2] <= 0.5)
        return [
            win("goal", crossed & (xp.abs(ball[:, 1]) <= self.target_y), 0),
            Outcome("ball past the goal line, wide", crossed, 1, keeper_wins),
            Outcome("ball moving back", (ball_v[:, 0] < 0) & (xp.linalg.norm(ball_v, axis=1)
                                                             > 1.0), 1, keeper_wins),
            Outcome("keeper strayed from its line",
                    xp.abs(root[:, 1, 0] - self.target_x) > 2.5, -1, (0.0, -GOAL_REWARD)),
            Outcome("both down or time limit", both_down | (batch.steps >= self.episode_limit),
                    1, keeper_wins),
        ]
