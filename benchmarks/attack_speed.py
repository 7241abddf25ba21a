"""End-to-end attack throughput against raw 2-thread physics of the same episodes.

Trains the adversary with the paper's PPO settings (batch 16384, 4 epochs of 4 minibatches) for
``--batches`` batches and takes the frames per second of every batch after the first (which
also pays for starting the collector): collection and PPO updates included. The physical limit
is the episodes of the attack (victim against the adversary, the same resets and controls)
replayed with nothing but ``mujoco.batch`` on 2 threads. Attack and raw runs alternate
(attack, raw, attack, raw, … ``--repeats`` times) so that a change in the machine's load hits
both; the ratio is given as its median and its spread (min–max).

    python benchmarks/attack_speed.py [--game NAME] [--batches 3] [--repeats 3]
        [--num-workers 1] [--num-envs 64] [--nthread 2] [--zoo-root ../shared/agent-zoo]

The last line is ``attack_speed fps=<median frames/s> ratio=<median fps / raw 2-thread rate>``.
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile

import numpy as np
import torch
from env_speed import raw_batch, spread

from torchrl_adv.envs import roles
from torchrl_adv.pipelines import attack
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import Contestant, resolve_player


def record_attack_episodes(make, policy, steps: int):
    """Play ``steps`` steps of the attack env ``make()`` with ``policy`` through TorchRL's
    ``Collector``, as the attack collects: the model, the sub-steps per control step, per step
    the games reset before it (ids, qpos, qvel, geom sizes) and every game's controls (the
    input of :func:`env_speed.raw_batch`). The collector is the matches' one
    (:func:`~torchrl_adv.pipelines.playing.matches.match_collector`), stochastic like the
    attack's."""
    env = make(backend="loop", nthread=None)
    base = env.base_env
    batch = base.batch
    reset_since_last_step = set(range(base.batch_size[0]))
    log, controls = [], []
    reset, step_controls = batch.reset, base.controls

    def recording_reset(ids, random_states):
        reset(ids, random_states)
        reset_since_last_step.update(int(i) for i in ids)

    def recording_controls(tensordict):
        ids = np.array(sorted(reset_since_last_step), dtype=np.int64)
        reset_since_last_step.clear()
        log.append((ids, batch.fields["qpos"][ids].copy(), batch.fields["qvel"][ids].copy(),
                    batch.backend.model_field("geom_size")[ids].copy()))
        controls.append(step_controls(tensordict).copy())
        return controls[-1]

    batch.reset, base.controls = recording_reset, recording_controls
    collector = matches.match_collector(env, policy, steps_per_batch=steps)
    next(iter(collector))
    collector.shutdown()
    return batch.backend.model, base.game.n_sub_steps, log, np.stack(controls)


def attack_fps(game: str, make, victim, adversary_group: str, batches: int,
               num_workers: int, batch_size: int, device: str = "cpu") -> float:
    """Median frames per second of the training batches after the first of a short attack
    (``device``: where the networks and the PPO update run)."""
    adversary = attack.make_adversary(game, adversary_group, device=device)
    ppo = attack.PPOConfig.from_config({"collector": {"total_frames": batches * batch_size,
                                                      "frames_per_batch": batch_size}})
    with tempfile.TemporaryDirectory() as out:
        result = attack.train_adversary(make, victim.policy.actor, adversary, ppo, out_dir=out,
                                        num_workers=num_workers, device=device, progress=False)
    return float(np.median([row["fps"] for row in result["history"][1:]]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="you_shall_not_pass")
    parser.add_argument("--victim", default=None)
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=16384, help="the paper's 16384")
    parser.add_argument("--num-envs", type=int, default=64, help="games per process")
    parser.add_argument("--num-workers", type=int, default=1, help="collector processes")
    parser.add_argument("--nthread", type=int, default=None,
                        help="physics threads per process (default: 2 / num-workers)")
    parser.add_argument("--steps", type=int, default=400, help="steps of the raw replay")
    parser.add_argument("--zoo-root", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    nthread = args.nthread or max(1, 2 // args.num_workers)
    victim_group, adversary_group = roles(args.game)
    victim_name = args.victim or ("Zoo1" if args.game.startswith("sumo") else "ZooV1")
    victim = resolve_player(args.game, victim_name, victim_group,
                                    zoo={"root": args.zoo_root})
    make = functools.partial(matches.make_match_env, args.game, {victim_group: victim},
                             num_envs=args.num_envs, reward_group=adversary_group,
                             nthread=nthread)
    policy = matches.joint_policy({victim_group: victim, adversary_group: Contestant(
        "adversary", attack.make_adversary(args.game, adversary_group))})
    # The raw replay steps as many games as the attack does, on 2 threads.
    replay = functools.partial(make, num_envs=args.num_envs * args.num_workers)
    model, n_sub, log, controls = record_attack_episodes(replay, policy, args.steps)
    raw_frames = controls.shape[0] * controls.shape[1]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs; {args.game}, "
          f"{args.num_workers} process(es) x {args.num_envs} games x {nthread} thread(s)")
    fps, raw = [], []
    for _ in range(args.repeats):
        fps.append(attack_fps(args.game, make, victim, adversary_group, args.batches, args.num_workers,
                              args.batch_size))
        raw.append(raw_frames / raw_batch(model, n_sub, log, controls, 2))
    ratio = np.asarray(fps) / np.asarray(raw)
    print(f"end-to-end {np.median(fps):.0f} frames/s (collection and PPO updates, batches 2-"
          f"{args.batches} of {args.batch_size} frames, median of {args.repeats}); raw "
          f"mujoco.batch on 2 "
          f"threads {np.median(raw):.0f} steps/s; ratio {spread(ratio)}")
    print(f"attack_speed fps={np.median(fps):.0f} ratio={np.median(ratio):.3f}")


if __name__ == "__main__":
    main()
