"""The games' transforms: masked observations for one group, the sparse outcome reward, and
the game's own goal reward scaled as the original attack code (hand-built episodes of each game)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv

from torchrl_adv.envs import GoalReward, MaskOpponent, OutcomeReward, make_env, mask_opponent


@pytest.mark.parametrize("game,group", [("kick_and_defend", "kicker"),
                                        ("sumo_humans", "player_0")])
def test_masking_kinds_touch_only_the_opponent_columns_of_one_group(game, group):
    plain = make_env(game, num_envs=4, seed=0)
    k = plain.groups.index(group)
    other = plain.groups[1 - k]
    reference = plain.reset()
    for kind in ("initialization", "zeros", "noise"):
        transform = mask_opponent(plain, group, kind=kind, noise_std=0.5)
        columns = transform.columns.numpy()
        assert set(columns) == set(np.concatenate(
            [np.arange(s.start, s.stop) for name, s in plain.game.observation_layout(k).items()
             if name in plain.game.opponent_segments(k)]))
        env = TransformedEnv(make_env(game, num_envs=4, seed=0), transform)
        td = env.reset()
        masked, true = td[group, "observation"], reference[group, "observation"]
        keep = np.setdiff1d(np.arange(masked.shape[-1]), columns)
        torch.testing.assert_close(masked[:, keep], true[:, keep])
        torch.testing.assert_close(td[other, "observation"], reference[other, "observation"])
        hidden = masked[:, columns]
        if kind == "initialization":
            expected = torch.as_tensor(plain.game.initial_observation(k)[columns],
                                       dtype=torch.float32)
            torch.testing.assert_close(hidden, expected.expand_as(hidden))
        elif kind == "zeros":
            assert (hidden == 0).all()
        else:
            noise = hidden - true[:, columns]
            assert 0.3 < noise.std().item() < 0.7


def test_unknown_mask_kind_is_refused():
    with pytest.raises(ValueError, match="Unknown mask kind"):
        MaskOpponent("runner", np.arange(3), np.zeros(3), kind="blur")
    with pytest.raises(ValueError, match="no group"):
        mask_opponent(make_env("ysnp"), "goalie")


def test_outcome_reward_is_sparse():
    env = TransformedEnv(make_env("you_shall_not_pass", num_envs=4, seed=0),
                         OutcomeReward("blocker", player=0))
    torch.manual_seed(0)
    td = env.rollout(600, break_when_any_done=False)
    reward = td["next", "blocker", "reward"].squeeze(-1)
    done = td["next", "done"].squeeze(-1)
    won = td["next", "winner"] == 0
    assert (reward[~done] == 0).all()
    assert (reward[done & won] == 1).all() and (reward[done & ~won] == -1).all()
    assert done.any()
    # the other group keeps the game's own reward
    assert not torch.equal(td["next", "runner", "reward"], torch.zeros_like(reward)[..., None])


# ---- the game's own sparse reward, as the original attack code trained on it ------------------
def _step_from(game: str, group: str, setup):
    """One zero-action step of a single ``game`` whose reset state ``setup(batch, qpos, qvel,
    layout)`` has edited, with ``group``'s reward replaced by :class:`GoalReward`."""
    env = TransformedEnv(make_env(game, num_envs=1, seed=0), GoalReward(group))
    td = env.reset()
    batch = env.base_env.batch
    qpos, qvel = (batch.xp.to_numpy(batch.fields[name][0]).copy() for name in ("qpos", "qvel"))
    setup(batch, qpos, qvel, batch.layout)
    batch.backend.set_state([0], qpos[None], qvel[None])
    return env.step(td.update(env.full_action_spec.zero()))["next"]


def _root(layout, k):
    return layout.players[k].qpos.start


def _set(*edits):
    """A state edit: ``(column of the player's root or None, offset, value)`` each."""
    def setup(batch, qpos, qvel, layout):
        for player, offset, value in edits:
            qpos[(0 if player is None else _root(layout, player)) + offset] = value
    return setup


def _time_limit(*extra):
    def setup(batch, qpos, qvel, layout):
        batch.steps[0] = 499
        for edit in extra:
            edit(batch, qpos, qvel, layout)
    return setup


def _keeper_touched(batch, qpos, qvel, layout):
    batch.state.touched[0] = True


@pytest.mark.parametrize("game,group,setup,done,reward", [
    # YSNP, the blocker: -G when the runner scores, 0 for a time-limit win (the outcome reward
    # gives +1 there); 0 while play goes on
    ("ysnp", "blocker", _set((1, 0, -4.6)), True, -10.0),
    ("ysnp", "blocker", _time_limit(), True, 0.0),
    ("ysnp", "blocker", _set(), False, 0.0),
    # Kick and Defend, the keeper: -G for a goal; a win is +G, +0.5G standing, +0.5G touched;
    # straying from its line is -G (a tie)
    ("kad", "keeper", _set((None, 0, 4.3), (None, 1, 1.0)), True, -10.0),
    ("kad", "keeper", _time_limit(), True, 15.0),
    ("kad", "keeper", _time_limit(_keeper_touched), True, 20.0),
    ("kad", "keeper", _set((1, 0, 1.0)), True, -10.0),
    # Sumo (auto contact), player 1: +G when the other falls, -G for both at the time limit
    ("sumo_humans", "player_1", _set((0, 2, 0.9)), True, 10.0),
    ("sumo_humans", "player_1", _time_limit(), True, -10.0),
])
def test_gym_compete_reward_is_the_games_goal_reward_times_0_01(game, group, setup, done,
                                                                  reward):
    step = _step_from(game, group, setup)
    assert bool(step["done"].all()) == done
    assert step[group, "reward"].item() == reward
    assert step[group, "reward"].item() == 0.01 * step[group, "goal_reward"].item()
    assert step[group, "dense_reward"].item() != 0  # the dense part stays reported
