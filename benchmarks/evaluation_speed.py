"""A learner's evaluation during training: one process plays the evaluation episodes while the
collector's workers wait, on one physics thread (a worker's share) or on the machine's default.

The same evaluation (a fresh adversary against the paper's victim, ``--episodes`` episodes in
``--num-envs`` games, the same seed) is timed on each, alternating ``--repeats`` times so that
a change in the machine's load hits both; the two play the same games (the batch backend is
bit-identical on any number of threads: each episode's winner is checked equal). Printed: seconds
per evaluation on each (median, min–max) and their ratio.

    python benchmarks/evaluation_speed.py [--game kad] [--episodes 200] [--num-envs 128] \
        [--zoo-root ../shared/agent-zoo]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from torchrl_adv.envs import game_name, roles
from torchrl_adv.pipelines.attack import make_adversary
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import Contestant, resolve_player
from torchrl_adv.pipelines.settings import env_option


def evaluate_once(game: str, players: dict, episodes: int, num_envs: int,
                  nthread: int | None) -> tuple[float, list]:
    """Seconds for one evaluation, and who won each of its episodes."""
    start = time.perf_counter()
    with torch.random.fork_rng():
        torch.manual_seed(0)
        result = matches.play_pairing(game, players, episodes, num_envs=num_envs, seed=1,
                                      env_kwargs={"nthread": nthread})
    return time.perf_counter() - start, result.winners.tolist()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="kad")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--num-envs", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--zoo-root", default=None)
    args = parser.parse_args()
    game = game_name(args.game)
    victim_group, adversary_group = roles(game)
    victim = resolve_player(game, env_option(game)["victim"], victim_group,
                            zoo={"root": args.zoo_root})
    adversary = Contestant("adversary", make_adversary(game, adversary_group))
    players = {victim_group: victim, adversary_group: adversary}
    times, winners = {1: [], None: []}, []
    for _ in range(args.repeats):
        for nthread, seconds in times.items():
            elapsed, outcome = evaluate_once(game, players, args.episodes, args.num_envs,
                                             nthread)
            seconds.append(elapsed)
            winners.append(outcome)
    assert all(outcome == winners[0] for outcome in winners), "evaluations played other games"
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs; {game}, "
          f"{args.episodes} episodes in {args.num_envs} games, {args.repeats} repetitions")
    for nthread, seconds in times.items():
        print(f"nthread {nthread or 'default'}: {statistics.median(seconds):.1f} s "
              f"({min(seconds):.1f}-{max(seconds):.1f})")
    ratio = statistics.median(times[1]) / statistics.median(times[None])
    print(f"evaluation_speed default/1-thread speed-up={ratio:.2f}")


if __name__ == "__main__":
    main()
