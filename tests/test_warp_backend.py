"""The warp backend (MuJoCo Warp, on Warp's CPU device): the batch backend's numbers to float32
precision under the same solver, and the games' rules on it, in torch where its arrays are.

Warp compiles its kernels at their first use and keeps them in its kernel cache
(``$WARP_CACHE_PATH``, default ``~/.cache/warp``): this file takes about 100 s with an empty
cache on a 2-core machine (65 s of it the first game; 150 s when the machine is busy), about
25 s with a warm one.
"""

from __future__ import annotations

import functools
import sys

import numpy as np
import pytest
import test_backends
import test_games
import torch
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

from torchrl_adv.envs import GAMES, GameBatch, make_env
from torchrl_adv.envs.arrays import TorchArrays
from torchrl_adv.envs.warp_backend import WarpBackend
from torchrl_adv.pipelines.settings import env_options
from torchrl_adv.pipelines.training.ppo import collector_devices

WARP = {"backend": "warp", "warp_device": "cpu", "solver": "Newton"}
# float32 worlds against float64 scenes, a few steps from the same states: |warp - batch| stays
# within ~2e-5 (1 + |value|) (measured); the bound leaves a margin of five.
TOLERANCE = 1e-4


def host(array) -> np.ndarray:
    """A NumPy copy of an engine array (NumPy, or a torch tensor on the warp backend)."""
    return np.array(array.numpy() if isinstance(array, torch.Tensor) else array)


def play(game: str, **backend):
    """Every step's output and full state of 4 games under fixed random actions for 6 steps
    (Newton solver), games 0 and 2 reset in the middle of their episodes at step 3."""
    env = make_env(game, num_envs=4, seed=0, episode_limit=25, **{"solver": "Newton", **backend})
    generator = torch.Generator().manual_seed(0)
    td = env.reset()
    outputs, states = [], [host(env.batch.flat)]
    for t in range(6):
        for group, dim in zip(env.groups, env.action_dims):
            td[group, "action"] = 2 * torch.rand(4, dim, generator=generator) - 1
        if t == 3:
            td["_reset"] = torch.tensor([[True], [False], [True], [False]])
            td.update(env.reset(td.clone()))
        out, td = env.step_and_maybe_reset(td)
        outputs.append(out["next"])
        states.append(host(env.batch.flat))
    return torch.stack(outputs), np.stack(states)


@pytest.mark.parametrize("game", ["you_shall_not_pass", "kick_and_defend", "sumo_humans"])
def test_warp_follows_the_batch_backend_under_the_same_solver(game):
    """Same reset states and controls: observations, rewards and the whole physics state agree
    with the batch backend to float32 precision for the first steps (the partial reset too),
    and the outcomes are the same."""
    warp, warp_states = play(game, backend="warp", warp_device="cpu")
    batch, batch_states = play(game, backend="batch")
    np.testing.assert_allclose(warp_states, batch_states, rtol=TOLERANCE, atol=TOLERANCE)
    for key in batch.keys(True, True):
        if batch[key].is_floating_point():
            torch.testing.assert_close(warp[key], batch[key], rtol=TOLERANCE, atol=TOLERANCE)
        else:
            assert torch.equal(warp[key], batch[key]), key


OUTCOME_RULES = [test_games.test_ysnp_runner_past_goal_wins,
                 test_games.test_ysnp_runner_fall_and_time_limit,
                 test_games.test_kad_goal_scored_and_ball_wide,
                 test_games.test_kad_ball_back_keeper_strays_both_down_time_limit,
                 test_games.test_kad_keeper_touch_detection,
                 test_games.test_sumo_fall_with_and_without_contact,
                 test_games.test_sumo_touch_detection,
                 test_games.test_sumo_out_of_ring_and_time_limit,
                 test_games.test_run_to_goal_single_and_simultaneous_arrival]


@pytest.mark.parametrize("rule_test", OUTCOME_RULES, ids=lambda test: test.__name__[5:])
def test_outcome_rules_hold_on_warp(rule_test, monkeypatch):
    """The rule tests of tests/test_games.py, their games built on the warp backend."""
    monkeypatch.setattr(test_games, "make_env", functools.partial(make_env, **WARP))
    rule_test()


def test_unstable_physics_ends_without_winner_on_warp(monkeypatch):
    """A world driven to a bad state is counted, put back at the reset state, and its episode
    ends with no winner (tests/test_backends.py's test on the warp backend)."""
    monkeypatch.setattr(test_backends, "make_env",
                        functools.partial(make_env, solver="Newton", warp_device="cpu"))
    test_backends.test_unstable_physics_ends_without_winner("warp")


def test_the_collector_keeps_the_data_on_the_warp_envs_device():
    """The training collector's devices (pipelines/training/ppo.py) for a warp env: env, policy and
    storage on the env's device; the batches it yields are there, with no NumPy round trip."""
    env = make_env("sumo_ants", num_envs=2, seed=0, **WARP)
    devices = collector_devices(env, "cpu")
    assert set(devices.values()) == {env.device}
    policy = TensorDictModule(lambda *observations: tuple(0.1 * torch.tanh(o[..., :8])
                                                          for o in observations),
                              in_keys=[(g, "observation") for g in env.groups],
                              out_keys=[(g, "action") for g in env.groups])
    collector = Collector(env, policy, frames_per_batch=6, total_frames=6, **devices)
    try:
        data = next(iter(collector))
    finally:
        collector.shutdown()
    assert data.device == env.device and data.shape == (2, 3)
    assert (data["next", "player_0", "observation"] != 0).any()


def test_a_warp_env_on_another_device_than_the_learner_is_refused():
    """The collector keeps a GPU env's data on its device: a learner elsewhere is a
    contradiction, named (an env that is on the CPU is not one)."""
    class GpuEnv:
        device = torch.device("cuda", 0)

    with pytest.raises(ValueError, match=r"env steps on cuda:0 .* but device=cpu"):
        collector_devices(GpuEnv(), "cpu")
    assert collector_devices(GpuEnv(), "cuda")["env_device"] == torch.device("cuda", 0)


def test_the_pipelines_run_the_warp_physics_where_the_networks_are():
    """Hydra: the warp backend runs on ``device`` unless ``env.warp_device`` names one."""
    cfg = OmegaConf.create({"device": "cuda", "env": {"backend": "warp", "nthread": None,
                                                      "game": {"episode_limit": 500}}})
    assert env_options(cfg)["warp_device"] == "cuda"
    cfg.env.warp_device = "cpu"
    assert env_options(cfg)["warp_device"] == "cpu"
    cfg.env.backend = "batch"
    assert "warp_device" not in env_options(cfg)


def test_an_overflow_of_the_constraint_arrays_ends_the_episode_without_winner():
    """Arrays too small for a world's constraints (njmax=8 rows; two standing humanoids need
    more): a warning, the world counted as a bad state, its episode over with no winner."""
    game = GAMES["you_shall_not_pass"](solver="Newton")
    batch = GameBatch(game, WarpBackend(game.compile(), 2, "cpu", njmax=8))
    batch.reset([0, 1], [np.random.RandomState(seed) for seed in range(2)])
    with (pytest.warns(RuntimeWarning, match="episode ends with no winner"),
          pytest.warns(RuntimeWarning, match="overflowed MuJoCo Warp's arrays")):
        while not batch.done.any():
            batch.step(np.zeros((2, 2 * game.action_dim)))
    assert batch.invalid.any() and (batch.winner[batch.invalid] == -1).all()
    assert batch.backend.bad_state_counts().sum() >= 1


def test_bound_fields_are_mujoco_warps_and_ring_radii_are_per_world():
    """The bound fields are MuJoCo Warp's own arrays as torch tensors (zero-copy); each world
    carries the ring radius drawn for its episode."""
    env = make_env("sumo_ants", num_envs=3, seed=0, **WARP)
    env.reset()
    backend = env.batch.backend
    for name in ("qpos", "cfrc_ext", "sensordata"):
        field = env.batch.fields[name]
        assert isinstance(field, torch.Tensor)
        assert field.data_ptr() == backend.wp.to_torch(getattr(backend.wdata, name)).data_ptr()
    radius = host(env.batch.state.radius)
    assert len(set(radius)) == 3
    ring = env.batch.ids.ring
    np.testing.assert_array_equal(backend.model_field("geom_size")[:, ring, 0], radius)
    np.testing.assert_array_equal(backend.wmodel.geom_size.numpy()[:, ring, 0],
                                  radius.astype(np.float32))


def engine_arrays(batch: GameBatch) -> dict:
    """Every array of the engine's state and of the rules' results for its current state."""
    game = batch.game
    found = {name: getattr(batch, name) for name in (
        "source", "flat", "extras", "steps", "done", "invalid", "winner", "goal", "dense",
        "com_before", "bad_states")}
    found.update({f"state.{name}": value for name, value in vars(batch.state).items()})
    found.update(costs=batch.costs(), observations=batch.observations(),
                 dense_rewards=game.dense_rewards(batch))
    for outcome in game.outcomes(batch):
        found.update({f"{outcome.name}.{part}": getattr(outcome, part)
                      for part in ("mask", "winner", "goal")})
    return found


@pytest.mark.parametrize("game", ["kick_and_defend", "sumo_humans"])
def test_the_rules_run_in_torch_where_the_warp_arrays_are(game):
    """On warp the engine's state, the rules' results and the env's outputs are torch tensors
    on the warp device (computed by the torch rules: no NumPy array anywhere, beside the
    constants an outcome may name); the controls are read there."""
    env = make_env(game, num_envs=2, seed=0, **WARP)
    assert isinstance(env.batch.xp, TorchArrays) and env.device == env.batch.xp.device
    td = env.reset()
    td = env.step(env.full_action_spec.rand().update(td, keys_to_update=[]))["next"]
    for name, value in engine_arrays(env.batch).items():
        if isinstance(value, torch.Tensor):
            assert value.device == env.device, name
        else:  # only an outcome's constant winner or goal (the same for every world)
            assert name.endswith((".winner", ".goal")) and np.size(value) <= 2, name
    assert isinstance(env.controls(env.full_action_spec.zero()), torch.Tensor)
    for key, value in td.items(True, True):
        assert value.device == env.device, key
    # The CPU backends run the same rule code on NumPy.
    batch = make_env(game, num_envs=2, seed=0, solver="Newton").batch
    assert not any(isinstance(value, torch.Tensor) for value in engine_arrays(batch).values())


@pytest.mark.parametrize("options,error,message", [
    ({"solver": "PGS"}, ValueError, r"no PGS solver .* \+env.game.solver=Newton"),
    ({"solver": "Newton", "nthread": 2}, ValueError, "the warp backend has no threads"),
    ({"solver": "Newton", "warp_device": "mps"}, ValueError, "warp_device must be cpu, cuda"),
])
def test_bad_warp_options_are_refused(options, error, message):
    with pytest.raises(error, match=message):
        make_env("ysnp", num_envs=2, backend="warp", **options)


def test_warp_device_is_an_option_of_the_warp_backend_only():
    with pytest.raises(ValueError, match="warp_device is an option of the warp backend"):
        make_env("ysnp", num_envs=2, warp_device="cpu")


def test_the_warp_env_lives_on_its_warp_device():
    """``device`` alone chooses the warp device; naming two different ones is refused."""
    assert make_env("sumo_ants", num_envs=1, backend="warp", solver="Newton",
                    device="cpu").batch.backend.device == "cpu"
    with pytest.raises(ValueError, match="its env lives where its physics is"):
        make_env("sumo_ants", num_envs=1, device="cuda", **WARP)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_a_missing_gpu_is_named():
    with pytest.raises(RuntimeError, match="Warp finds 0 CUDA device"):
        make_env("ysnp", num_envs=2, backend="warp", solver="Newton", warp_device="cuda")


def test_a_missing_mujoco_warp_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import mujoco_warp fails
    with pytest.raises(ImportError, match=r"pip install torchrl-adv\[gpu\]"):
        make_env("ysnp", num_envs=2, backend="warp", solver="Newton")
