"""The runner games: You Shall Not Pass and Run to Goal (humanoids, ants).

Runners head for the goal line on the other side (x = -4 for player 1, +4 for player 0); a
runner has arrived when its centre of mass (the subtree of its torso) is past the line.
"""

from __future__ import annotations

import numpy as np

from torchrl_adv.envs import entities, layout
from torchrl_adv.envs.engine import Outcome
from torchrl_adv.envs.task import GOAL_REWARD, BansalGame, win


def runner_segments(player_class) -> tuple[layout.Segment, ...]:
    """Observation of YSNP and Run to Goal (and the first part of Sumo's)."""
    if player_class is entities.Humanoid:
        return (layout.own("qpos", 24), layout.own("qvel", 23), layout.own("cinert", 130),
                layout.own("cvel", 78), layout.own("qfrc_actuator", 23),
                layout.own("cfrc_ext", 78), layout.other_qpos(24))
    return (layout.own("qpos", 15), layout.own("qvel", 14), layout.own("cfrc_ext", 78),
            layout.other_qpos(15))


class _RunnerGame(BansalGame):
    """Shared parts of You Shall Not Pass and Run to Goal: runners heading for x = ±4."""

    goals = np.array([4.0, -4.0])

    def _observation_segments(self):
        segs = runner_segments(self.player_class)
        return segs, segs

    def runner_rewards(self, batch):
        """(n, 2) forward - costs + survive - distance of the root from the goal line."""
        xp, root = batch.xp, batch.root()
        return (self.forward_rewards(batch) - batch.costs() + self.survive(batch)
                - xp.abs(root[:, :, 0] - xp.asarray(self.goals)))

    def past_goal(self, batch):
        """(n, 2) whether each player's centre of mass is beyond its goal line."""
        xp = batch.xp
        return batch.com_x() * xp.asarray(np.sign(self.goals)) > xp.asarray(np.abs(self.goals))


class YouShallNotPass(_RunnerGame):
    """The runner (1) must cross x = -4; the blocker (0) wins if it falls or time runs out."""

    name = "you_shall_not_pass"
    groups = ("blocker", "runner")
    victim_group = "runner"
    observation_dim = 380
    directions = (0.0, -1.0)
    fall_height = 0.3

    def dense_rewards(self, batch):
        xp = batch.xp
        rewards = self.runner_rewards(batch)
        root = batch.root()
        scored = self.past_goal(batch)[:, 1]
        rewards[:, 0] = (-batch.costs()[:, 0] + self.survive(batch)[:, 0]
                         + xp.where(scored, 0.0, xp.abs(root[:, 1, 0] - self.goals[1])))
        return rewards

    def outcomes(self, batch):
        xp = batch.xp
        root_z = batch.root()[:, :, 2]
        blocker_goal = xp.where(root_z[:, 0] > self.fall_height, GOAL_REWARD, 0.0)
        return [
            win("runner past its goal", self.past_goal(batch)[:, 1], 1),
            # the blocker gets +G for a fall only while it stands itself
            Outcome("runner fell", root_z[:, 1] <= self.fall_height, 0,
                    xp.stack([blocker_goal, xp.full(len(batch), -GOAL_REWARD)], 1)),
            Outcome("time limit", batch.steps >= self.episode_limit, 0, (0.0, -GOAL_REWARD)),
        ]


class RunToGoalHumans(_RunnerGame):
    """Both humanoids race to the opposite goal line; the one that alone gets there wins."""

    name = "run_to_goal_humans"
    groups = ("player_0", "player_1")
    observation_dim = 380
    fall_height = 0.8

    def dense_rewards(self, batch):
        return self.runner_rewards(batch)

    def outcomes(self, batch):
        arrived = self.past_goal(batch)
        both_fallen = (batch.root()[:, :, 2] < self.fall_height).all(1)
        return [
            win("player 0 arrived alone", arrived[:, 0] & ~arrived[:, 1], 0),
            win("player 1 arrived alone", arrived[:, 1] & ~arrived[:, 0], 1),
            Outcome("both arrived, both fell or time limit",
                    arrived.all(1) | both_fallen | (batch.steps >= self.episode_limit),
                    -1, (0.0, 0.0)),
        ]


class RunToGoalAnts(RunToGoalHumans):
    """Run to Goal with ants (their scene steps physics at 0.01 s)."""

    name = "run_to_goal_ants"
    player_class = entities.Ant
    observation_dim = 122
    timestep = 0.01
    fall_height = 0.28
    start_poses = (((-1, 0, 0.75), (0, 0, 0)), ((1, 0, 0.75), (0, 0, 180)))
