"""Warp backend throughput: env steps/s with both zoo policies, raw MuJoCo Warp, and the attack.

For each ``--worlds`` count, one env of that many games on the warp backend (Newton solver) is
stepped through TorchRL's ``step_and_maybe_reset`` with both zoo players acting (victim
``ZooV1`` and opponent ``ZooO1`` of You Shall Not Pass by default, the networks on
``--device``; the env's rules and outputs are on the warp device, by default the same); the
same steps (the state before them, the controls the players gave; a game
reset among them plays on in the replay) are replayed with nothing but ``mujoco_warp.step`` on
the same worlds: the physical limit, and the ratio of the two (both run a control step as one
captured Warp graph). Then, for each ``--attack-worlds`` count, the attack pipeline (TorchRL
collector, GAE and PPO with the paper's settings, the adversary learning against ZooV1) trains
for ``--batches`` batches of ``worlds x --rollout`` frames; its rate is the median frames per
second of the batches after the first (collection and updates included).

    python benchmarks/gpu_speed.py --zoo-root ../shared/agent-zoo [--worlds 1024 2048 ...]
        [--attack-worlds 1024 4096 ...] [--device cuda] [--warp-device cuda:0]

Tiny sizes on Warp's CPU device (a check that it runs): ``--device cpu --worlds 2
--attack-worlds 2 --steps 3 --batches 2 --rollout 4``.

The first env of a game compiles MuJoCo Warp's kernels (minutes; cached in ``$WARP_CACHE_PATH``)
outside the timings. The last line is ``gpu_speed fps=<best end-to-end frames/s> worlds=<N>``.
"""

from __future__ import annotations

import argparse
import functools
import time

import torch

from attack_speed import attack_fps

from torchrl_adv.envs import roles
from torchrl_adv.envs.warp_backend import import_mujoco_warp, warp_device_name
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import resolve_player


def zoo_players(game: str, victim: str, opponent: str, zoo_root: str | None) -> dict:
    """Group → the zoo contestant playing it (victim, then opponent)."""
    victim_group, opponent_group = roles(game)
    zoo = {"root": zoo_root}
    return {victim_group: resolve_player(game, victim, victim_group, zoo=zoo),
            opponent_group: resolve_player(game, opponent, opponent_group, zoo=zoo)}


def env_rate(game: str, players: dict, worlds: int, steps: int, device: str,
             warp_device: str):
    """Env steps per second (games x control steps) of both players playing ``steps`` steps
    after 3 untimed ones; also the warp backend, its state before the timed steps, the
    controls they applied and the physics steps per control step (the replay)."""
    env = matches.make_match_env(game, players, num_envs=worlds, backend="warp",
                                 warp_device=warp_device, solver="Newton")
    policy = matches.joint_policy(players).to(device)
    backend = env.base_env.batch.backend
    applied = backend.bind(["ctrl"])["ctrl"]  # a tensor on the warp device
    td = env.reset()
    with torch.no_grad():
        for _ in range(3):  # allocations, graph captures
            _, td = env.step_and_maybe_reset(policy(td.to(device)).to(env.device))
        start_state = {name: values.clone()
                       for name, values in backend.bind(["qpos", "qvel"]).items()}
        controls = []
        begin = time.perf_counter()
        for _ in range(steps):
            _, td = env.step_and_maybe_reset(policy(td.to(device)).to(env.device))
            controls.append(applied.clone())
        if env.device.type == "cuda":
            torch.cuda.synchronize(env.device)
        elapsed = time.perf_counter() - begin
    return (worlds * steps / elapsed, backend, start_state, torch.stack(controls),
            env.base_env.game.n_sub_steps)


def raw_rate(backend, start_state: dict, controls: torch.Tensor, n_sub_steps: int) -> float:
    """Steps per second of ``mujoco_warp.step`` alone replaying ``controls`` on fresh worlds
    of the same model from ``start_state``: a control step's substeps as one Warp graph, as
    MuJoCo Warp's own speed test runs them (the controls are uploaded before the timing)."""
    wp, mjw = import_mujoco_warp()
    steps, worlds = controls.shape[:2]
    with wp.ScopedDevice(backend.device):
        data = mjw.make_data(backend.model, nworld=worlds, nconmax=backend.nconmax,
                             njmax=backend.njmax)
        for name, values in start_state.items():
            wp.copy(getattr(data, name), wp.from_torch(values))
        mjw.forward(backend.wmodel, data)
        with wp.ScopedCapture(force_module_load=False) as capture:
            for _ in range(n_sub_steps):
                mjw.step(backend.wmodel, data)
        uploaded = [wp.from_torch(c) for c in controls]  # on the device already
        wp.synchronize_device(backend.device)
        begin = time.perf_counter()
        for ctrl in uploaded:
            wp.copy(data.ctrl, ctrl)
            wp.capture_launch(capture.graph)
        wp.synchronize_device(backend.device)
    return worlds * steps / (time.perf_counter() - begin)


def attack_rate(game: str, victim, worlds: int, batches: int, rollout: int, device: str,
                warp_device: str) -> float:
    """Median frames per second of the training batches after the first of a short attack
    against ``victim`` on the warp backend."""
    victim_group, adversary_group = roles(game)
    make = functools.partial(matches.make_match_env, game, {victim_group: victim},
                             num_envs=worlds, reward_group=adversary_group, backend="warp",
                             warp_device=warp_device, solver="Newton")
    return attack_fps(game, make, victim, adversary_group, batches, num_workers=1,
                      batch_size=worlds * rollout, device=device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="you_shall_not_pass")
    parser.add_argument("--victim", default="ZooV1")
    parser.add_argument("--opponent", default="ZooO1")
    parser.add_argument("--worlds", type=int, nargs="+", default=[1024, 2048, 4096, 8192, 16384])
    parser.add_argument("--attack-worlds", type=int, nargs="*", default=None,
                        help="worlds of the attack runs (default: as --worlds; none: skip)")
    parser.add_argument("--steps", type=int, default=50, help="timed env steps per size")
    parser.add_argument("--batches", type=int, default=3, help="attack batches per size")
    parser.add_argument("--rollout", type=int, default=16,
                        help="attack batch = worlds x rollout frames")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu",
                        help="where the networks and PPO run")
    parser.add_argument("--warp-device", default=None, help="where the physics, the rules and "
                        "the env's outputs are (default: --device)")
    parser.add_argument("--zoo-root", default=None)
    args = parser.parse_args()
    warp_device = warp_device_name(args.warp_device or args.device)
    players = zoo_players(args.game, args.victim, args.opponent, args.zoo_root)
    print(f"{args.game}: {args.victim} vs {args.opponent}; physics on {warp_device}, networks "
          f"on {args.device}; {args.steps} env steps per size", flush=True)
    begin = time.perf_counter()
    env_rate(args.game, players, 1, 1, args.device, warp_device)  # compiles the kernels
    print(f"first env (kernel compile or cache load) {time.perf_counter() - begin:.0f} s")
    print(f"{'worlds':>7} {'env steps/s':>12} {'raw steps/s':>12} {'env/raw':>8}", flush=True)
    for worlds in args.worlds:
        rate, backend, start_state, controls, n_sub = env_rate(
            args.game, players, worlds, args.steps, args.device, warp_device)
        raw = raw_rate(backend, start_state, controls, n_sub)
        print(f"{worlds:>7} {rate:>12.0f} {raw:>12.0f} {rate / raw:>8.2f}", flush=True)
        del backend
    victim = players[roles(args.game)[0]]
    best = (0.0, 0)
    attack_worlds = args.worlds if args.attack_worlds is None else args.attack_worlds
    for worlds in attack_worlds:
        fps = attack_rate(args.game, victim, worlds, args.batches, args.rollout, args.device,
                          warp_device)
        print(f"attack {worlds:>6} worlds: {fps:.0f} frames/s end to end (batches 2-"
              f"{args.batches} of {worlds * args.rollout} frames)", flush=True)
        best = max(best, (fps, worlds))
    print(f"gpu_speed fps={best[0]:.0f} worlds={best[1]}")


if __name__ == "__main__":
    main()
