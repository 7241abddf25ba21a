"""Environment throughput against raw MuJoCo stepping of the same model, on the same machine.

For each game, ``--num-envs`` games in one process are stepped through TorchRL's
``step_and_maybe_reset`` with fixed random actions, on each backend. The same episodes (same
reset states, same controls) are replayed with nothing but MuJoCo: ``mujoco.mj_step`` of one
``MjData`` per game on one thread (the physical limit per core), and ``mujoco.batch`` on
``--threads`` threads. Env and raw runs alternate (env, raw, env, raw, … ``--repeats`` times)
so that a change in the machine's load hits both; each line gives the median ratio and its
spread (min–max over the repetitions).

    python benchmarks/env_speed.py [--game NAME] [--num-envs 32] [--steps 300] [--repeats 5]

With ``--round-robin`` raw ``mj_step`` is also timed one step of every game after the other,
as a batch steps them (the caches' share of the gap: game after game keeps one game's data in
the caches for all its steps), and a line per game gives that rate over game after game and
the env's over it.

Columns: ``loop/raw`` and ``batch1/raw`` (env at 1 thread over raw ``mj_step``);
``batch2/batch1`` (2-thread scaling of the env); ``batch2/raw2`` (env at 2 threads over raw
2-thread ``mujoco.batch``). The last line is ``env_speed ratio=<worst batch1/raw>``.
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import mujoco
import numpy as np
import torch
from mujoco import batch as mujoco_batch

from torchrl_adv.envs import MUJOCO_GAMES, make_env


def fixed_actions(game: str, num_envs: int, steps: int, seed: int = 0) -> list:
    env = make_env(game, num_envs=num_envs)
    torch.manual_seed(seed)
    return [env.full_action_spec.rand() for _ in range(steps)]


def run_env(game: str, num_envs: int, actions: list, backend: str, nthread=None) -> float:
    """Seconds to step the env through all ``actions``."""
    env = make_env(game, num_envs=num_envs, seed=0, backend=backend, nthread=nthread)
    td = env.reset()
    start = time.perf_counter()
    for step_actions in actions:
        td.update(step_actions)
        _, td = env.step_and_maybe_reset(td)
    return time.perf_counter() - start


def record_episodes(game: str, num_envs: int, actions: list):
    """The model, and per step: the games reset before it (ids, qpos, qvel, ring size) and
    every game's controls."""
    env = make_env(game, num_envs=num_envs, seed=0, backend="loop")
    td = env.reset()
    batch = env.batch
    every = np.arange(num_envs)

    def resets(ids):
        return (ids, batch.fields["qpos"][ids].copy(), batch.fields["qvel"][ids].copy(),
                batch.backend.model_field("geom_size")[ids].copy())

    log = [resets(every)]
    controls = []
    for step_actions in actions:
        td.update(step_actions)
        controls.append(env.controls(td))
        out, td = env.step_and_maybe_reset(td)
        log.append(resets(np.flatnonzero(out["next", "done"].reshape(-1).numpy())))
    return batch.backend.model, env.game.n_sub_steps, log[:-1], np.stack(controls)


def raw_mj_step(model, n_sub, log, controls) -> float:
    """Seconds of ``mj_step`` alone over the recorded episodes, one game after the other."""
    steps, num_envs = controls.shape[:2]
    elapsed = 0.0
    for i in range(num_envs):
        m = copy.copy(model)
        d = mujoco.MjData(m)
        for t in range(steps):
            ids, qpos, qvel, geom_size = log[t]
            row = np.flatnonzero(ids == i)
            if row.size:
                d.qpos[:], d.qvel[:], m.geom_size[:] = qpos[row[0]], qvel[row[0]], geom_size[row[0]]
                mujoco.mj_forward(m, d)
            d.ctrl[:] = controls[t, i]
            start = time.perf_counter()
            mujoco.mj_step(m, d, nstep=n_sub)
            elapsed += time.perf_counter() - start
    return elapsed


def raw_round_robin(model, n_sub, log, controls) -> float:
    """Seconds of ``mj_step`` alone over the recorded episodes, one step of every game after
    the other (as a batch steps them: each game's data has left the caches by its next
    step)."""
    steps, num_envs = controls.shape[:2]
    models = [copy.copy(model) for _ in range(num_envs)]
    datas = [mujoco.MjData(m) for m in models]
    elapsed = 0.0
    for t in range(steps):
        ids, qpos, qvel, geom_size = log[t]
        for row, i in enumerate(ids):
            datas[i].qpos[:], datas[i].qvel[:] = qpos[row], qvel[row]
            models[i].geom_size[:] = geom_size[row]
            mujoco.mj_forward(models[i], datas[i])
        start = time.perf_counter()
        for m, d, c in zip(models, datas, controls[t]):
            d.ctrl[:] = c
            mujoco.mj_step(m, d, nstep=n_sub)
        elapsed += time.perf_counter() - start
    return elapsed


def raw_batch(model, n_sub, log, controls, nthread: int) -> float:
    """Seconds of ``mujoco.batch`` stepping alone over the recorded episodes."""
    steps, num_envs = controls.shape[:2]
    batch = mujoco_batch.Batch(model, num_envs, nthread)
    qpos, qvel, ctrl = batch.bind("qpos"), batch.bind("qvel"), batch.bind("ctrl")
    geom_size = batch.expand("geom_size")
    elapsed = 0.0
    for t in range(steps):
        ids, q, v, size = log[t]
        if ids.size:
            qpos[ids], qvel[ids], geom_size[ids] = q, v, size
            batch.forward(ids.astype(np.int32))
        ctrl[:] = controls[t]
        start = time.perf_counter()
        batch.step(nstep=n_sub)
        elapsed += time.perf_counter() - start
    return elapsed


def spread(values) -> str:
    values = np.asarray(values)
    return f"{np.median(values):.2f} ({values.min():.2f}-{values.max():.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", choices=sorted(MUJOCO_GAMES), action="append")
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--round-robin", action="store_true",
                        help="also time raw mj_step one step of every game after the other "
                             "(the caches' share of the gap), one line per game after the "
                             "table")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs; "
          f"{args.num_envs} games, {args.steps} steps, {args.repeats} repetitions")
    header = ("game", "raw/s", "loop/raw", "batch1/raw", "raw2/s", "batch2/batch1",
              "batch2/raw2")
    print("{:<19} {:>7} {:>16} {:>16} {:>7} {:>16} {:>16}".format(*header))
    worst, cache_lines = [], []
    for game in args.game or sorted(MUJOCO_GAMES):
        actions = fixed_actions(game, args.num_envs, args.steps)
        model, n_sub, log, controls = record_episodes(game, args.num_envs, actions)
        frames = args.steps * args.num_envs
        run_env(game, args.num_envs, actions[:30], "batch", 1)  # warm-up
        rates = {key: [] for key in ("loop", "batch1", "batch2", "raw", "raw2")}
        for _ in range(args.repeats):
            rates["loop"].append(frames / run_env(game, args.num_envs, actions, "loop"))
            rates["raw"].append(frames / raw_mj_step(model, n_sub, log, controls))
            rates["batch1"].append(frames / run_env(game, args.num_envs, actions, "batch", 1))
            rates["raw"].append(frames / raw_mj_step(model, n_sub, log, controls))
            rates["batch2"].append(frames / run_env(game, args.num_envs, actions, "batch",
                                                    args.threads))
            rates["raw2"].append(frames / raw_batch(model, n_sub, log, controls, args.threads))
            if args.round_robin:
                rates.setdefault("round_robin", []).append(
                    frames / raw_round_robin(model, n_sub, log, controls))
        raw = np.asarray(rates["raw"]).reshape(-1, 2)  # the raw runs beside loop and batch1
        loop_ratio = np.asarray(rates["loop"]) / raw[:, 0]
        batch_ratio = np.asarray(rates["batch1"]) / raw[:, 1]
        scaling = np.asarray(rates["batch2"]) / np.asarray(rates["batch1"])
        batch2_ratio = np.asarray(rates["batch2"]) / np.asarray(rates["raw2"])
        worst.append(np.median(batch_ratio))
        print(f"{game:<19} {np.median(raw):>7.0f} {spread(loop_ratio):>16} "
              f"{spread(batch_ratio):>16} {np.median(rates['raw2']):>7.0f} "
              f"{spread(scaling):>16} {spread(batch2_ratio):>16}")
        if args.round_robin:
            round_robin = np.asarray(rates["round_robin"]) / raw[:, 1]
            cache_lines.append(f"{game}: raw mj_step round-robin / game after game "
                               f"{spread(round_robin)}; batch1 / round-robin "
                               f"{spread(np.asarray(rates['batch1']) / rates['round_robin'])}")
    for line in cache_lines:
        print(line)
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(f"env_speed ratio={min(worst):.3f}")


if __name__ == "__main__":
    main()
