"""The physics backends: "batch" (mujoco.batch, threads) gives exactly the numbers of "loop"."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest
import torch

from torchrl_adv.envs import MUJOCO_GAMES, make_env

VARIANTS = [(game, {}) for game in sorted(MUJOCO_GAMES)] + [("sumo_humans", {"auto_contact": False}),
                                                      ("sumo_ants", {"auto_contact": False})]


def play(backend: str, game: str, seed: int, nthread=None, steps: int = 60, **game_kwargs):
    """Every step's output of 4 games under fixed random actions; finished episodes restart
    (at the latest at the 25-step time limit), and some games are reset in the middle of their
    episodes at steps 20 and 40."""
    env = make_env(game, num_envs=4, seed=seed, backend=backend, nthread=nthread,
                   episode_limit=25, **game_kwargs)
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    outputs, states = [], []
    for t in range(steps):
        for group, dim in zip(env.groups, env.action_dims):
            td[group, "action"] = 2 * torch.rand(4, dim, generator=generator) - 1
        if t in (20, 40):
            td["_reset"] = torch.tensor([[True], [False], [t == 40], [False]])
            td.update(env.reset(td.clone()))
        out, td = env.step_and_maybe_reset(td)
        outputs.append(out["next"])
        states.append(env.batch.flat.copy())
    return torch.stack(outputs), np.stack(states)


@pytest.mark.parametrize("nthread", [1, 2])
@pytest.mark.parametrize("game,game_kwargs", VARIANTS)
def test_batch_backend_is_bit_identical_to_loop(game, game_kwargs, nthread):
    """Same seeds (same reset states), same controls: the batch backend gives exactly the
    loop's observations, rewards, outcomes and full physics state, at every step."""
    for seed in (0, 1):
        loop, loop_states = play("loop", game, seed, **game_kwargs)
        batch, batch_states = play("batch", game, seed, nthread=nthread, **game_kwargs)
        np.testing.assert_array_equal(batch_states, loop_states)
        assert set(batch.keys(True, True)) == set(loop.keys(True, True))
        for key in loop.keys(True, True):
            assert torch.equal(batch[key], loop[key]), key
        assert loop["done"].any()  # episodes ended (and restarted) along the way


def test_contact_forces_are_those_of_mj_rne_post_constraint():
    """cfrc_ext is what mj_rnePostConstraint gives: after a reset at the reset state, after a
    control step at the start of the step's last substep (where MuJoCo evaluates sensors)."""
    env = make_env("you_shall_not_pass", num_envs=1, seed=0, backend="loop")
    env.reset()
    model, data = env.physics[0].model.ptr, env.physics[0].data.ptr
    check = mujoco.MjData(model)
    check.qpos[:], check.qvel[:] = data.qpos, data.qvel
    mujoco.mj_forward(model, check)
    mujoco.mj_rnePostConstraint(model, check)
    np.testing.assert_array_equal(env.batch.fields["cfrc_ext"][0], check.cfrc_ext)
    rng = np.random.default_rng(0)
    for _ in range(30):
        data.ctrl[:] = rng.uniform(-0.4, 0.4, model.nu)
        mujoco.mj_step(model, data, nstep=4)
        mujoco.mj_copyData(check, model, data)
        mujoco.mj_forward(model, check)
        mujoco.mj_rnePostConstraint(model, check)
        mujoco.mj_step(model, data)
        np.testing.assert_array_equal(data.cfrc_ext, check.cfrc_ext)
    assert np.abs(data.cfrc_ext).sum() > 0


def random_close_states(env, rng, count: int, anchor: int, mover: slice):
    """States with random joints, player ``anchor`` at the origin and the free body at qpos
    ``mover`` (the other player's root, or the ball) placed close to it."""
    layout = env.batch.layout
    root = layout.players[anchor].qpos.start
    for _ in range(count):
        qpos = layout.qpos0 + rng.uniform(-0.3, 0.3, layout.qpos0.size)
        qpos[root:root + 3] = 0.0, 0.0, rng.uniform(0.3, 1.5)
        qpos[mover] = rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(0.3, 1.5)
        yield qpos


@pytest.mark.parametrize("game", ["sumo_humans", "sumo_ants", "kick_and_defend"])
def test_contact_sensors_say_what_the_contact_list_says(game):
    """The touch rules read contact sensors: at any state they agree with MuJoCo's list of
    contacts (Sumo: a geom of player 0 penetrates one of player 1; Kick and Defend: a keeper
    geom touches the ball)."""
    env = make_env(game, seed=0, backend="loop", **({} if game == "kick_and_defend"
                                                    else {"auto_contact": False}))
    env.reset()
    batch, data = env.batch, env.physics.data.ptr
    owner = batch.layout.geom_owner
    ball = mujoco.mj_name2id(env.physics.model.ptr, mujoco.mjtObj.mjOBJ_GEOM, "ball/ball")
    rng = np.random.default_rng(1)
    seen = []
    if game == "kick_and_defend":  # the ball around the keeper
        states = random_close_states(env, rng, 200, anchor=1, mover=slice(0, 3))
    else:  # player 1 around player 0
        root = batch.layout.players[1].qpos.start
        states = random_close_states(env, rng, 200, anchor=0, mover=slice(root, root + 3))
    for qpos in states:
        batch.backend.set_state([0], qpos[None], np.zeros((1, data.qvel.size)))
        batch.record()
        pairs, dist = data.contact.geom[:data.ncon], data.contact.dist[:data.ncon]
        if game == "kick_and_defend":
            with_ball = pairs[(pairs == ball).any(1)]
            expected = bool((owner[with_ball] == 1).any())
        else:
            owners = owner[pairs]
            expected = bool(np.any((owners.sum(1) == 1) & (owners.min(1) >= 0) & (dist < 0)))
        batch.state.touched[:] = False
        env.game.track_contacts(batch)
        assert batch.state.touched[0] == expected
        seen.append(expected)
    assert 0 < sum(seen) < len(seen)  # both cases occurred


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_unstable_physics_ends_without_winner(backend):
    """MuJoCo resets a scene that meets a bad state silently inside a substep: the warning
    counters catch it, and the episode ends with no winner (truncated)."""
    env = make_env("you_shall_not_pass", num_envs=2, seed=0, backend=backend)
    td = env.reset()
    qpos, qvel = (env.batch.xp.to_numpy(env.batch.fields[name][1:2]).copy()
                  for name in ("qpos", "qvel"))
    env.batch.backend.set_state([1], qpos, np.full_like(qvel, 1e12))
    with pytest.warns(RuntimeWarning, match="non-finite or unstable"):
        out = env.step(td.update(env.full_action_spec.zero()))["next"]
    assert out["truncated"][1] and out["done"][1] and out["winner"][1] == -1
    assert not out["done"][0]
    assert torch.isfinite(out["runner", "observation"]).all()


@pytest.mark.parametrize("options,message", [
    ({"backend": "gpu"}, "backend must be one of 'batch', 'loop'"),
    ({"nthread": -1}, r"nthread must be an integer >= 0 \(threads of the batch backend; 0: all"),
    ({"nthread": 1.5}, "nthread must be an integer >= 0"),
    ({"backend": "loop", "nthread": 2}, "the loop backend steps on one thread"),
])
def test_bad_backend_options_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        make_env("ysnp", num_envs=2, **options)


def test_batch_backend_threads():
    assert make_env("sumo_ants", num_envs=2).batch.backend.batch.nthread == min(
        2, os.cpu_count())
    assert make_env("sumo_ants", num_envs=2, nthread=1).batch.backend.batch.nthread == 1


def test_physics_of_a_batch_env_follow_the_batch():
    """With the batch backend, env.physics are copies kept at the batch's state (rendering)."""
    env = make_env("sumo_humans", num_envs=2, seed=0)
    td = env.reset()
    physics = env.physics
    for _ in range(3):
        td = env.step(env.full_action_spec.rand().update(td, keys_to_update=[]))["next"]
        for i, scene in enumerate(physics):
            np.testing.assert_array_equal(scene.data.ptr.qpos, env.batch.fields["qpos"][i])
            assert scene.model.ptr.geom_size[env.batch.ids.ring, 0] == env.batch.state.radius[i]
