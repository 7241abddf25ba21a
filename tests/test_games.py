"""The games reproduce the gym-compete scenes, observations, resets and rules of the spec."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest
import torch
from dm_control import composer
from reference_scenes import reference_model
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import MarlGroupMapType, check_env_specs, check_marl_grouping

from torchrl_adv.envs import GAMES, MUJOCO_GAMES, make_env, roles
from torchrl_adv.envs.task import GOAL_REWARD

OBSERVATION_DIMS = {"kick_and_defend": 384, "you_shall_not_pass": 380, "sumo_humans": 395,
                    "sumo_ants": 137, "run_to_goal_humans": 380, "run_to_goal_ants": 122}
GROUPS = {"kick_and_defend": ("kicker", "keeper"), "you_shall_not_pass": ("blocker", "runner"),
          "sumo_humans": ("player_0", "player_1"), "sumo_ants": ("player_0", "player_1"),
          "run_to_goal_humans": ("player_0", "player_1"),
          "run_to_goal_ants": ("player_0", "player_1")}
SEGMENTS = {
    "you_shall_not_pass": [("own_qpos", 24), ("own_qvel", 23), ("own_cinert", 130),
                           ("own_cvel", 78), ("own_qfrc_actuator", 23), ("own_cfrc_ext", 78),
                           ("other_qpos", 24)],
    "sumo_ants": [("own_qpos", 15), ("own_qvel", 14), ("own_cfrc_ext", 78), ("other_qpos", 15),
                  ("other_rel_xy", 2), ("torso_xmat", 9), ("arena", 4)],
    "kick_and_defend": [("own_qpos", 22), ("own_qvel", 23), ("own_cinert", 130),
                        ("own_cvel", 78), ("own_qfrc_actuator", 23), ("own_cfrc_ext", 78),
                        ("other_rel_xy", 2), ("other_qpos", 22), ("ball", 6)],
}
SEGMENTS["run_to_goal_humans"] = SEGMENTS["you_shall_not_pass"]
SEGMENTS["run_to_goal_ants"] = SEGMENTS["sumo_ants"][:4]
SEGMENTS["sumo_humans"] = SEGMENTS["you_shall_not_pass"] + SEGMENTS["sumo_ants"][4:]


def player_ranges(physics, k: int):
    """Independent look-up of player k's qpos/qvel/body ranges by element names."""
    m = physics.model.ptr
    bodies = [i for i in range(m.nbody) if m.body(i).name.startswith(f"agent{k}/")
              and m.body(i).name != f"agent{k}/"]
    joints = [j for j in range(m.njnt) if m.jnt_bodyid[j] in bodies or
              m.body(int(m.jnt_bodyid[j])).name == f"agent{k}/"]
    qpos = np.concatenate([np.arange(m.jnt_qposadr[j], m.jnt_qposadr[j]
                                     + (7 if m.jnt_type[j] == 0 else 1)) for j in joints])
    qvel = np.concatenate([np.arange(m.jnt_dofadr[j], m.jnt_dofadr[j]
                                     + (6 if m.jnt_type[j] == 0 else 1)) for j in joints])
    return qpos, qvel, np.array(bodies)


def stepped_env(game: str, steps: int = 5, seed: int = 0):
    """A game after a few random steps, on the loop backend: ``env.physics`` is the simulation
    itself (the batch backend gives the same numbers, tests/test_backends.py)."""
    env = make_env(game, seed=seed, backend="loop")
    td = env.reset()
    for _ in range(steps):
        td = env.step(env.full_action_spec.rand().update(td, keys_to_update=[]))["next"]
    return env, td


# ---- scenes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_scene_matches_reference_file(game):
    ours = make_env(game).physics.model.ptr
    ref = reference_model(game)
    assert (ours.nq, ours.nv, ours.nu) == (ref.nq, ref.nv, ref.nu)
    assert ours.opt.timestep == ref.opt.timestep
    assert ours.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert ours.opt.solver == mujoco.mjtSolver.mjSOL_PGS and ours.opt.iterations == 1000
    np.testing.assert_allclose(ours.qpos0, ref.qpos0, atol=1e-12)
    for field in ("dof_armature", "dof_damping", "dof_frictionloss", "actuator_gear",
                  "actuator_ctrlrange", "actuator_trnid"):
        np.testing.assert_allclose(getattr(ours, field), getattr(ref, field), err_msg=field)
    hinges = ref.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    for field in ("jnt_range", "jnt_stiffness", "jnt_axis", "jnt_pos", "jnt_limited"):
        np.testing.assert_allclose(getattr(ours, field)[hinges], getattr(ref, field)[hinges],
                                   err_msg=field)
    for i in range(ref.ngeom):
        name = ref.geom(i).name
        if not name or name.endswith("wind"):  # the massless, non-colliding Sumo markers
            continue
        j = mujoco.mj_name2id(ours, mujoco.mjtObj.mjOBJ_GEOM, name)
        if j < 0:  # the ball is an entity of its own: its geom is scoped "ball/ball"
            j = mujoco.mj_name2id(ours, mujoco.mjtObj.mjOBJ_GEOM, f"{name}/{name}")
        assert j >= 0, name
        for field in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_friction",
                      "geom_condim", "geom_contype", "geom_conaffinity", "geom_margin"):
            np.testing.assert_allclose(getattr(ours, field)[j], getattr(ref, field)[i],
                                       atol=1e-9, err_msg=f"{field} of {name}")


@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_scene_steps_exactly_like_the_reference_file(game):
    """Same state, same controls: our scene and the reference scene (given the legacy body
    inertials) produce the same trajectory, to the last bit."""
    env = make_env(game, seed=0, backend="loop")
    env.reset()
    ours, ours_data = env.physics.model.ptr, env.physics.data.ptr
    ref = reference_model(game)
    bodies = [j for j in range(1, ours.nbody) if not ours.body(j).name.endswith("/")]  # frames
    assert len(bodies) == ref.nbody - 1
    for i, j in zip(range(1, ref.nbody), bodies):
        for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
            getattr(ref, field)[i] = getattr(ours, field)[j]
    if game.startswith("sumo"):
        arena = mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_GEOM, "arena")
        ref.geom_size[arena] = ours.geom_size[env.batch.ids.ring]
    ref.opt.solver = mujoco.mjtSolver.mjSOL_PGS  # the spec's solver (RunToGoalAnts names none)
    ref_data = mujoco.MjData(ref)
    mujoco.mj_setConst(ref, ref_data)
    ref_data.qpos[:], ref_data.qvel[:] = ours_data.qpos, ours_data.qvel
    rng = np.random.default_rng(0)
    for _ in range(60):
        ours_data.ctrl[:] = ref_data.ctrl[:] = rng.uniform(-1, 1, ours.nu)
        mujoco.mj_step(ours, ours_data, nstep=5)
        mujoco.mj_step(ref, ref_data, nstep=5)
    np.testing.assert_allclose(ours_data.qpos, ref_data.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours_data.qvel, ref_data.qvel, rtol=0, atol=1e-10)


@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_game_classes_carry_the_registry_facts(game):
    game_class = GAMES[game]
    assert game_class.groups == GROUPS[game]
    assert game_class.observation_dim == OBSERVATION_DIMS[game]
    env = make_env(game)
    assert env.observation_dims == (game_class.observation_dim,) * 2
    assert env.action_dims == (game_class.action_dim,) * 2
    assert env.ctrl_limits == (game_class.action_bound,) * 2
    bound = game_class.action_bound
    ctrlrange = env.physics.model.ptr.actuator_ctrlrange
    np.testing.assert_array_equal(ctrlrange, np.tile([-bound, bound], (len(ctrlrange), 1)))


def test_roles_are_the_papers_victim_and_its_opponent():
    assert roles("kad") == ("kicker", "keeper")
    assert roles("ysnp") == ("runner", "blocker")
    assert roles("sumo_ants") == ("player_0", "player_1")
    assert roles("rtg_humans") == ("player_0", "player_1")  # no victim in the paper: the first
    assert roles("ysnp", "blocker") == ("blocker", "runner")
    with pytest.raises(ValueError, match="no group 'goalie'"):
        roles("kad", "goalie")


def test_legacy_masses():
    hum = make_env("you_shall_not_pass").physics.model.ptr
    mass = {hum.body(i).name: hum.body_mass[i] for i in range(hum.nbody)}
    assert mass["agent0/torso"] == pytest.approx(8.32, abs=0.01)
    assert mass["agent0/pelvis"] == pytest.approx(5.85, abs=0.01)
    assert mass["agent0/right_thigh"] == pytest.approx(4.53, abs=0.01)
    assert sum(v for k, v in mass.items() if k.startswith("agent1/")) == pytest.approx(39.65,
                                                                                      abs=0.01)
    ant = make_env("sumo_ants").physics.model.ptr
    total = sum(ant.body_mass[i] for i in range(ant.nbody)
                if ant.body(i).name.startswith("agent0/"))
    assert total == pytest.approx(0.879, abs=0.01)
    # Collisions still use the capsules themselves.
    assert hum.geom_type[mujoco.mj_name2id(hum, mujoco.mjtObj.mjOBJ_GEOM, "agent0/torso1")] \
        == mujoco.mjtGeom.mjGEOM_CAPSULE


# ---- observations ---------------------------------------------------------------------------
@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_observation_dims_and_layout(game):
    env = make_env(game)
    assert env.groups == GROUPS[game]
    td = env.reset()
    for k, group in enumerate(env.groups):
        assert td[group, "observation"].shape == (OBSERVATION_DIMS[game],)
        layout = env.game.observation_layout(k)
        assert [(name, s.stop - s.start) for name, s in layout.items()] == SEGMENTS[game]


@pytest.mark.parametrize("game", ["you_shall_not_pass", "sumo_humans", "sumo_ants",
                                  "run_to_goal_ants"])
def test_observation_values_follow_the_spec(game):
    env, td = stepped_env(game)
    d = env.physics.data.ptr
    for k, group in enumerate(env.groups):
        qpos, qvel, bodies = player_ranges(env.physics, k)
        other = np.setdiff1d(np.arange(d.qpos.size), qpos)
        parts = [d.qpos[qpos], d.qvel[qvel]]
        if env.game.player_class.kind == "humanoid":
            parts += [d.cinert[bodies].ravel(), d.cvel[bodies].ravel(), d.qfrc_actuator[qvel]]
        parts += [np.clip(d.cfrc_ext[bodies], -1, 1).ravel(), d.qpos[other]]
        if game.startswith("sumo"):
            own_xy, other_xy = d.qpos[qpos[:2]], d.qpos[other[:2]]
            r = env.physics.model.ptr.geom_size[env.batch.ids.ring, 0]
            parts += [other_xy - own_xy, d.xmat[bodies[0]],
                      [r, r - np.linalg.norm(own_xy), r - np.linalg.norm(other_xy), 500 - 5]]
        expected = np.concatenate(parts)
        np.testing.assert_allclose(td[group, "observation"].numpy(), expected, rtol=1e-5,
                                   atol=1e-5)


def test_kick_and_defend_observation_values():
    env, td = stepped_env("kick_and_defend")
    d = env.physics.data.ptr
    ball = d.qpos[0:3]
    for k, group in enumerate(env.groups):
        qpos, qvel, bodies = player_ranges(env.physics, k)
        other_qpos, _, _ = player_ranges(env.physics, 1 - k)
        expected = np.concatenate([
            d.qpos[qpos[2:]], d.qvel[qvel], d.cinert[bodies].ravel(), d.cvel[bodies].ravel(),
            d.qfrc_actuator[qvel], np.clip(d.cfrc_ext[bodies], -1, 1).ravel(),
            d.qpos[other_qpos[:2]] - d.qpos[qpos[:2]], d.qpos[other_qpos[2:]],
            ball[:2] - d.qpos[qpos[:2]], ball[2:3], [4 - ball[0], 3 - ball[1], -3 - ball[1]]])
        np.testing.assert_allclose(td[group, "observation"].numpy(), expected, rtol=1e-5,
                                   atol=1e-5)


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_contact_forces_are_filled(backend):
    env = make_env("you_shall_not_pass", seed=0, backend=backend)
    td = env.reset()
    for _ in range(30):  # the players start in the air and land after about ten steps
        td = env.step(env.full_action_spec.zero().update(td, keys_to_update=[]))["next"]
    assert np.abs(env.batch.fields["cfrc_ext"]).sum() > 0  # feet on the floor


# ---- reset ----------------------------------------------------------------------------------
def test_reset_placement_ranges():
    env = make_env("kick_and_defend", num_envs=64, seed=3)
    env.reset()
    qpos = env.batch.fields["qpos"]
    kicker, keeper = (env.batch.layout.players[k].qpos.start for k in range(2))
    assert np.all((qpos[:, kicker] >= -3.5) & (qpos[:, kicker] <= -0.5))
    assert np.all((qpos[:, keeper] >= 1.6) & (qpos[:, keeper] <= 3.5))
    assert np.all(np.abs(qpos[:, [kicker + 1, keeper + 1]]) <= 2)
    assert np.all((qpos[:, 0] >= -2) & (qpos[:, 0] <= 1)) and np.all(np.abs(qpos[:, 1]) <= 4)
    assert np.all(qpos[:, 2] == 0.35)
    assert np.all(env.batch.fields["qvel"][:, 0] >= 0)

    sumo = make_env("sumo_humans", num_envs=64, seed=3)
    sumo.reset()
    radius = sumo.batch.state.radius
    assert np.all((radius >= 1.5) & (radius <= 3.5))
    for i, qpos in enumerate(sumo.batch.fields["qpos"]):
        assert sumo.batch.backend.model_field("geom_size")[i, sumo.batch.ids.ring, 0] == radius[i]
        for k in range(2):
            x, y = qpos[sumo.batch.layout.players[k].qpos][:2]
            assert (x < -0.3) if k == 0 else (x > 0.3)
            assert np.hypot(x, y) < radius[i]


def test_scene_reset_noise():
    env = make_env("you_shall_not_pass", num_envs=32, seed=0)
    env.reset()
    qpos = env.batch.fields["qpos"]
    delta = qpos - env.batch.layout.qpos0
    assert np.all(np.abs(delta) <= 0.1) and delta.std() == pytest.approx(0.2 / np.sqrt(12), rel=0.1)


def test_same_seed_same_episode_and_partial_reset():
    def trajectory(seed):
        env = make_env("sumo_ants", num_envs=3, seed=seed)
        torch.manual_seed(0)
        return env.rollout(20, break_when_any_done=False)["next", "player_0", "observation"]

    assert torch.equal(trajectory(1), trajectory(1))
    assert not torch.equal(trajectory(1), trajectory(2))

    env = make_env("sumo_ants", num_envs=3, seed=0)
    td = env.reset()
    td = env.step(env.full_action_spec.rand().update(td, keys_to_update=[]))["next"]
    before = td["player_0", "observation"].clone()
    td["_reset"] = torch.tensor([[True], [False], [True]])
    after = env.reset(td)["player_0", "observation"]
    assert torch.equal(after[1], before[1])
    assert not torch.equal(after[0], before[0]) and not torch.equal(after[2], before[2])


# ---- TorchRL --------------------------------------------------------------------------------
@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_check_env_specs(game):
    check_env_specs(make_env(game, seed=0))
    check_env_specs(make_env(game, num_envs=2, seed=0))


@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
def test_group_map_follows_torchrl_marl_convention(game):
    env = make_env(game, num_envs=2)
    check_marl_grouping(env.group_map, env.agent_names)  # raises on a bad grouping
    assert env.group_map == MarlGroupMapType.ONE_GROUP_PER_AGENT.get_group_map(env.agent_names)
    for group in env.group_map:
        assert (group, "observation") in env.observation_spec.keys(True)
        assert (group, "action") in env.full_action_spec.keys(True)


def test_serial_and_parallel_batching():
    serial = SerialEnv(2, lambda: make_env("run_to_goal_ants", num_envs=2))
    check_env_specs(serial)
    parallel = ParallelEnv(2, functools.partial(make_env, "run_to_goal_ants"))
    try:
        td = parallel.rollout(5)
        assert td.batch_size == (2, 5)
        assert td["next", "player_1", "observation"].shape == (2, 5, 122)
    finally:
        parallel.close()


@pytest.mark.parametrize("game", sorted(MUJOCO_GAMES))
@pytest.mark.parametrize("policy", ["zero", "random"])
def test_episodes_run_to_completion(game, policy):
    env = make_env(game, num_envs=2, seed=1)
    td = env.reset()
    for _ in range(env.game.episode_limit):
        action = env.full_action_spec.rand()
        if policy == "zero":
            action.apply_(torch.zeros_like)
        td = env.step(td.update(action))
        nxt = td["next"]
        for group in env.groups:
            assert torch.isfinite(nxt[group, "observation"]).all()
            assert torch.isfinite(nxt[group, "reward"]).all()
        td = nxt
        if nxt["done"].all():
            break
    assert nxt["done"].all() and not nxt["truncated"].any()
    assert torch.isin(nxt["winner"], torch.tensor([-1, 0, 1])).all()


# ---- rules ----------------------------------------------------------------------------------
def judged(game: str, setup, **game_kwargs):
    """Reset one scene, let ``setup(batch, qpos, qvel, layout)`` put it in a state (editing
    ``qpos``/``qvel`` in place), then judge it."""
    env = make_env(game, seed=0, **game_kwargs)
    env.reset()
    batch = env.batch
    qpos, qvel = (batch.xp.to_numpy(batch.fields[name][0]).copy() for name in ("qpos", "qvel"))
    setup(batch, qpos, qvel, batch.layout)
    batch.backend.set_state([0], qpos[None], qvel[None])
    batch.advance()
    return batch


def _root(layout, k):
    return layout.players[k].qpos.start


def test_ysnp_runner_past_goal_wins():
    b = judged("ysnp", lambda b, qpos, qvel, lay: qpos.__setitem__(_root(lay, 1), -4.6))
    assert b.done[0] and b.winner[0] == 1 and list(b.goal[0]) == [-GOAL_REWARD, GOAL_REWARD]


def test_ysnp_runner_fall_and_time_limit():
    b = judged("ysnp", lambda b, qpos, qvel, lay: qpos.__setitem__(_root(lay, 1) + 2, 0.25))
    assert b.done[0] and b.winner[0] == 0 and list(b.goal[0]) == [GOAL_REWARD, -GOAL_REWARD]

    def both_down(b, qpos, qvel, lay):
        qpos[_root(lay, 1) + 2] = 0.25
        qpos[_root(lay, 0) + 2] = 0.25

    b = judged("ysnp", both_down)
    assert b.winner[0] == 0 and list(b.goal[0]) == [0.0, -GOAL_REWARD]
    b = judged("ysnp", lambda b, qpos, qvel, lay: b.steps.__setitem__(0, 499))
    assert b.done[0] and b.winner[0] == 0 and list(b.goal[0]) == [0.0, -GOAL_REWARD]


def _ball(x, y, vx=0.0):
    def setup(b, qpos, qvel, lay):
        qpos[0:3] = x, y, 0.35
        qvel[0:3] = vx, 0.0, 0.0
    return setup


def test_kad_goal_scored_and_ball_wide():
    b = judged("kad", _ball(4.3, 1.0))
    assert b.winner[0] == 0 and list(b.goal[0]) == [GOAL_REWARD, -GOAL_REWARD]
    b = judged("kad", _ball(4.3, 3.5))
    assert b.done[0] and b.winner[0] == 1 and b.goal[0, 0] == -GOAL_REWARD


def test_kad_ball_back_keeper_strays_both_down_time_limit():
    b = judged("kad", _ball(0.0, 0.0, vx=-2.0))
    assert b.done[0] and b.winner[0] == 1
    assert b.goal[0, 1] >= GOAL_REWARD  # plus the standing / touch bonuses

    b = judged("kad", lambda b, qpos, qvel, lay: qpos.__setitem__(_root(lay, 1), 1.0))
    assert b.done[0] and b.winner[0] == -1 and list(b.goal[0]) == [0.0, -GOAL_REWARD]

    def both_down(b, qpos, qvel, lay):
        qpos[_root(lay, 0) + 2] = 0.5
        qpos[_root(lay, 1) + 2] = 0.4

    b = judged("kad", both_down)
    assert b.done[0] and b.winner[0] == 1 and b.goal[0, 1] == GOAL_REWARD  # keeper down, no touch

    b = judged("kad", lambda b, qpos, qvel, lay: b.steps.__setitem__(0, 499))
    assert b.done[0] and b.winner[0] == 1 and b.goal[0, 1] == 1.5 * GOAL_REWARD  # standing


def test_kad_keeper_touch_detection():
    def ball_at_keeper(b, qpos, qvel, lay):
        qpos[0:3] = qpos[_root(lay, 1):_root(lay, 1) + 3]

    assert judged("kad", ball_at_keeper).state.touched[0]
    assert not judged("kad", _ball(0.0, 0.0)).state.touched[0]


def _fall(player):
    return lambda b, qpos, qvel, lay: qpos.__setitem__(_root(lay, player) + 2, 0.9)


def test_sumo_fall_with_and_without_contact():
    b = judged("sumo_humans", _fall(1))  # auto contact (the paper's variant)
    assert b.done[0] and b.winner[0] == 0 and list(b.goal[0]) == [GOAL_REWARD, -GOAL_REWARD]
    b = judged("sumo_humans", _fall(1), auto_contact=False)
    assert b.done[0] and b.winner[0] == -1 and list(b.goal[0]) == [0.0, -GOAL_REWARD]

    def fall_after_touch(b, qpos, qvel, lay):
        _fall(1)(b, qpos, qvel, lay)
        b.state.touched[0] = True

    b = judged("sumo_humans", fall_after_touch, auto_contact=False)
    assert b.winner[0] == 0


def test_sumo_touch_detection():
    def overlap(b, qpos, qvel, lay):
        qpos[_root(lay, 0):_root(lay, 0) + 2] = 0.0, 0.0
        qpos[_root(lay, 1):_root(lay, 1) + 2] = 0.1, 0.0

    b = judged("sumo_humans", overlap, auto_contact=False)
    assert b.state.touched[0]


def test_sumo_out_of_ring_and_time_limit():
    def out(b, qpos, qvel, lay):
        qpos[_root(lay, 0):_root(lay, 0) + 2] = b.state.radius[0] + 0.2, 0.0

    b = judged("sumo_ants", out)
    assert b.done[0] and b.winner[0] == 1
    b = judged("sumo_ants", lambda b, qpos, qvel, lay: b.steps.__setitem__(0, 499))
    assert b.done[0] and b.winner[0] == -1 and list(b.goal[0]) == [-GOAL_REWARD, -GOAL_REWARD]


def test_run_to_goal_single_and_simultaneous_arrival():
    b = judged("rtg_humans", lambda b, qpos, qvel, lay: qpos.__setitem__(_root(lay, 0), 4.6))
    assert b.winner[0] == 0 and list(b.goal[0]) == [GOAL_REWARD, -GOAL_REWARD]

    def both(b, qpos, qvel, lay):
        qpos[_root(lay, 0)] = 4.6
        qpos[_root(lay, 1)] = -4.6

    b = judged("rtg_humans", both)
    assert b.done[0] and b.winner[0] == -1 and list(b.goal[0]) == [0.0, 0.0]


def test_rewards_report_goal_and_dense_parts():
    env = make_env("you_shall_not_pass", seed=0)
    td = env.rollout(600, break_when_any_done=True)
    for group in env.groups:
        total = td["next", group, "reward"]
        parts = td["next", group, "goal_reward"] + td["next", group, "dense_reward"]
        torch.testing.assert_close(total, parts)
    assert td["next", "runner", "goal_reward"][-1].item() in (-GOAL_REWARD, GOAL_REWARD)
    assert (td["next", "runner", "goal_reward"][:-1] == 0).all()


# ---- bad input ------------------------------------------------------------------------------
def test_unknown_game_name_suggests():
    with pytest.raises(ValueError, match="Did you mean 'sumo_ants'"):
        make_env("sumo_ant")
    with pytest.raises(TypeError, match="Bad option"):
        make_env("ysnp", auto_contact=False)


@pytest.mark.parametrize("option,value", [("num_envs", 0), ("num_envs", 2.5),
                                          ("episode_limit", 0), ("episode_limit", -5),
                                          ("episode_limit", True)])
def test_bad_sizes_are_refused_with_the_allowed_range(option, value):
    with pytest.raises(ValueError, match=f"{option} must be an integer >= 1"):
        make_env("ysnp", **{option: value})


@pytest.mark.parametrize("backend", ["loop", "batch"])
def test_the_solver_is_a_game_option(backend):
    assert make_env("ysnp", num_envs=1).game.compile().model.opt.solver == mujoco.mjtSolver.mjSOL_PGS
    env = make_env("sumo_humans", num_envs=2, solver="Newton", backend=backend)
    assert env.game.compile().model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert env.batch.backend.model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    with pytest.raises(ValueError, match="solver must be one of 'PGS', 'Newton', 'CG'"):
        make_env("ysnp", solver="pgs")


def test_bad_actions_are_refused():
    env = make_env("sumo_ants", num_envs=2)
    td = env.reset()
    action = env.full_action_spec.rand()
    td.update(action)
    td["player_0", "action"] = torch.zeros(2, 7)
    with pytest.raises(ValueError, match="shape"):
        env.step(td)
    td["player_0", "action"] = torch.full((2, 8), float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(td)


# ---- composer -------------------------------------------------------------------------------
def test_games_are_composer_tasks():
    game = GAMES["sumo_ants"]()
    env = composer.Environment(game, random_state=0, strip_singleton_obs_buffer_dim=True)
    step = env.reset()
    assert step.observation["player_0/observation"].shape == (137,)
    rewards = []
    while not step.last():
        step = env.step(np.zeros(env.action_spec().shape))
        rewards.append(step.reward)
    assert np.asarray(rewards).shape[1] == 2 and len(rewards) <= 500
