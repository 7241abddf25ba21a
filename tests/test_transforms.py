"""The games' transforms: masked observations for one group, and the sparse outcome reward."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv

from torchrl_adv.envs import MaskOpponent, OutcomeReward, make_env, mask_opponent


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
