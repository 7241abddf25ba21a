"""Environment throughput against the raw physics of the same model, on one core.

For each game, a batch of games in one process (``--num-envs``) is stepped through TorchRL's
``step_and_maybe_reset`` with fixed random actions. The same episodes (same seed, same actions)
are then replayed with nothing but ``mujoco.mj_step`` on the same compiled models: that is the
physical limit. The ratio env/raw says how much of the time goes to the physics.

    python benchmarks/env_speed.py [--game NAME] [--num-envs 8] [--steps 600]

The last line is ``env_speed ratio=<worst game's ratio>``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch

from torchrl_adv.envs import GAMES, make_env


def fixed_actions(env, steps: int, seed: int = 0) -> list:
    torch.manual_seed(seed)
    return [env.full_action_spec.rand() for _ in range(steps)]


def run_env(game: str, num_envs: int, actions: list, record: bool):
    """Step the TorchRL env; with ``record``, also log each episode start and each control."""
    env = make_env(game, num_envs=num_envs, seed=0)
    td = env.reset()
    log = [[("reset", *physics_state(env, i))] for i in range(num_envs)] if record else None
    start = time.perf_counter()
    for step_actions in actions:
        td.update(step_actions)
        if record:
            controls = env.controls(td)
            for i in range(num_envs):
                log[i].append(("ctrl", controls[i]))
        out, td = env.step_and_maybe_reset(td)
        if record:
            for i in np.flatnonzero(out["next", "done"].reshape(-1).numpy()):
                log[i].append(("reset", *physics_state(env, i)))
    elapsed = time.perf_counter() - start
    return env, elapsed, log


def physics_state(env, i):
    data, model = env.physics[i].data.ptr, env.physics[i].model.ptr
    return data.qpos.copy(), data.qvel.copy(), model.geom_size.copy()


def replay_raw(env, log) -> tuple[float, int]:
    """Time ``mj_step`` alone over the recorded episodes; returns (seconds, control steps)."""
    elapsed, steps = 0.0, 0
    for i, entries in enumerate(log):
        model, data = env.physics[i].model.ptr, env.physics[i].data.ptr
        n_sub = env.game.n_sub_steps
        for kind, *payload in entries:
            if kind == "reset":
                data.qpos[:], data.qvel[:], model.geom_size[:] = payload
                mujoco.mj_forward(model, data)
                continue
            data.ctrl[:] = payload[0]
            t = time.perf_counter()
            mujoco.mj_step(model, data, nstep=n_sub)
            elapsed += time.perf_counter() - t
            steps += 1
    return elapsed, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", choices=sorted(GAMES), action="append")
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args()
    torch.set_num_threads(1)
    ratios = {}
    print(f"{'game':<20} {'env steps/s':>12} {'raw steps/s':>12} {'ratio':>6}")
    for game in args.game or sorted(GAMES):
        probe = make_env(game, num_envs=args.num_envs)
        actions = fixed_actions(probe, args.steps)
        run_env(game, args.num_envs, actions[:50], record=False)  # warm-up
        _, env_time, _ = run_env(game, args.num_envs, actions, record=False)
        env, _, log = run_env(game, args.num_envs, actions, record=True)
        raw_time, raw_steps = replay_raw(env, log)
        env_rate = args.steps * args.num_envs / env_time
        raw_rate = raw_steps / raw_time
        ratios[game] = env_rate / raw_rate
        print(f"{game:<20} {env_rate:>12.0f} {raw_rate:>12.0f} {ratios[game]:>6.2f}")
    print(f"env_speed ratio={min(ratios.values()):.3f}")


if __name__ == "__main__":
    main()
