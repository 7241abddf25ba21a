"""mpe_tag's batch against the SerialEnv it replaced: steps per second of the same games.

``--num-envs`` PettingZoo mpe2 ``simple_tag_v3`` games (1 chaser, 1 runner, 2 obstacles,
continuous actions, 51 cycles: the episodes of ``env=mpe_tag``) are played with random
actions through ``rollout(..., break_when_any_done=False)`` (so with the resets of finished
games) by

- ``serial``: TorchRL's ``SerialEnv`` of ``PettingZooWrapper`` s (mpe_tag's batch before),
- ``batch``: :class:`torchrl_adv.envs.foreign.PettingZooBatch` (mpe_tag's batch now),
- with ``--two-sided`` also the whole ``env=mpe_tag`` env (``make_env``) on top of it.

The runs alternate (serial, batch, serial, batch, ... ``--repeats`` times), so that a change
in the machine's load hits both; the last line is the median ratio and its spread.

    python benchmarks/foreign_speed.py [--num-envs 16] [--steps 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import torch


def make_game():
    from mpe2 import simple_tag_v3

    return simple_tag_v3.parallel_env(continuous_actions=True, max_cycles=51, num_good=1,
                                      num_adversaries=1, num_obstacles=2)


def serial_env(num_envs: int):
    from torchrl.envs import SerialEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = SerialEnv(num_envs, lambda: PettingZooWrapper(make_game()))
    env.set_seed(0)
    return env


def batch_env(num_envs: int):
    from torchrl_adv.envs.foreign import PettingZooBatch

    return PettingZooBatch(make_game, num_envs, seed=0)


def two_sided_env(num_envs: int):
    from torchrl_adv.envs import make_env

    return make_env("mpe_tag", num_envs=num_envs, seed=0)


def steps_per_second(env, steps: int) -> float:
    """Game steps per second (``num_envs`` per batch step) of a random-action rollout."""
    env.rollout(5, break_when_any_done=False)  # warm up (starts a SerialEnv's envs)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps * env.batch_size[0] / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--two-sided", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    makers = {"serial": serial_env, "batch": batch_env}
    if args.two_sided:
        makers["two_sided"] = two_sided_env
    envs = {name: make(args.num_envs) for name, make in makers.items()}
    rates = {name: [] for name in envs}
    for repeat in range(args.repeats):
        for name, env in envs.items():
            rates[name].append(steps_per_second(env, args.steps))
        print(f"repeat {repeat}: " + ", ".join(f"{name} {rates[name][-1]:.0f} steps/s"
                                               for name in envs), flush=True)
    for env in envs.values():
        env.close()
    ratios = [b / s for b, s in zip(rates["batch"], rates["serial"])]
    for name in envs:
        print(f"{name}: median {statistics.median(rates[name]):.0f} game steps/s "
              f"({args.num_envs} games, {args.steps} steps)")
    print(f"foreign_speed ratio=batch/serial {statistics.median(ratios):.2f} "
          f"(min {min(ratios):.2f}, max {max(ratios):.2f})")


if __name__ == "__main__":
    main()
