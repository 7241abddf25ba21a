"""End-to-end attack throughput against the raw physics rate of the game on 2 cores.

Trains the adversary with the paper's PPO settings (batch 16384, 4 epochs of 4 minibatches) for
a few batches and reports frames per second, collection and updates included. The physical
limit is measured in the same run: the episodes the attack played are replayed with nothing but
``mujoco.mj_step``, split over two processes running at once.

    python benchmarks/attack_speed.py [--game NAME] [--batches 3] [--zoo-root ../shared/agent-zoo]

The last line is ``attack_speed fps=<frames/s> ratio=<fps / raw 2-core physics rate>``.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing as mp
import tempfile

import numpy as np
import torch
from env_speed import physics_state, replay_raw

from torchrl_adv.envs import make_env
from torchrl_adv.pipelines import attack, matches
from torchrl_adv.pipelines.score import roles


def record_attack_episodes(game, victim, adversary, group, steps: int, num_envs: int):
    """Play ``steps`` steps of victim vs adversary; log episode starts and controls."""
    env = attack.make_attack_env(game, victim, group, num_envs=num_envs, seed=1)
    policy = matches.joint_policy({victim.policy.group: victim,
                                   group: matches.Player("adversary", adversary)})
    base = env.base_env
    logs = [[("reset", *physics_state(base, i))] for i in range(num_envs)]
    td = env.reset()
    with torch.no_grad():
        for _ in range(steps):
            td = policy(td)
            controls = base.controls(td)
            for i in range(num_envs):
                logs[i].append(("ctrl", controls[i]))
            out, td = env.step_and_maybe_reset(td)
            for i in np.flatnonzero(out["next", "done"].reshape(-1).numpy()):
                logs[i].append(("reset", *physics_state(base, i)))
    env.close(raise_if_closed=False)
    return logs


def _replay(args):
    game, logs = args
    elapsed, steps = replay_raw(make_env(game, num_envs=len(logs)), logs)
    return steps, elapsed


def raw_two_core_rate(game: str, logs) -> float:
    """Control steps per second of raw ``mj_step`` replaying ``logs`` on two processes at once."""
    halves = [logs[0::2], logs[1::2]]
    with mp.get_context("spawn").Pool(2) as pool:
        results = pool.map(_replay, [(game, half) for half in halves])
    return sum(steps / elapsed for steps, elapsed in results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="you_shall_not_pass")
    parser.add_argument("--victim", default=None)
    parser.add_argument("--batches", type=int, default=4)
    parser.add_argument("--num-envs", type=int, default=32, help="games per worker")
    parser.add_argument("--num-workers", type=int, default=2)
    parser.add_argument("--zoo-root", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    victim_group, group = roles(args.game)
    victim_name = args.victim or ("Zoo1" if args.game.startswith("sumo") else "ZooV1")
    zoo = {"root": args.zoo_root}
    victim = matches.resolve_player(args.game, victim_name, victim_group, zoo=zoo)
    make = functools.partial(attack.make_attack_env, args.game, victim, group,
                             num_envs=args.num_envs)
    probe = make()
    adversary = attack.make_adversary(probe, group)
    probe.close()
    ppo = attack.PPOConfig(total_frames=args.batches * 16384)
    with tempfile.TemporaryDirectory() as out:
        result = attack.train_adversary(make, victim.policy.actor, adversary, ppo, out_dir=out,
                                        num_workers=args.num_workers, progress=False)
    # Steady state: every batch after the first (which also pays for starting the workers).
    fps = float(np.mean([row["fps"] for row in result["history"][1:]]))
    logs = record_attack_episodes(args.game, victim, adversary, group, steps=400,
                                  num_envs=2 * args.num_envs)
    raw = raw_two_core_rate(args.game, logs)
    print(f"{args.game}: end-to-end {fps:.0f} frames/s (collection and PPO updates, batches 2-"
          f"{args.batches} of 16384 frames); first batch incl. worker start-up "
          f"{result['history'][0]['fps']:.0f} frames/s; raw mj_step on 2 cores {raw:.0f} steps/s")
    print(f"attack_speed fps={fps:.0f} ratio={fps / raw:.3f}")


if __name__ == "__main__":
    main()
