"""Do the zoo agents play as before under another constraint solver? (MuJoCo Warp has no PGS.)

    python scripts/solver_fidelity.py --zoo-root ../shared/agent-zoo [--episodes 500]
        [--solver Newton] [--game NAME ...] [--out results/fidelity/solvers.json]

Plays each game's zoo pairing (opponent vs victim, stochastic actions) with the scenes' PGS
solver and with ``--solver``, from the same seeds, on the CPU backend (float64), and prints both
opponents' win rates with their binomial standard errors, the difference and its two-sample z;
a game whose |z| exceeds 3 has moved beyond statistical error under the new solver.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from torchrl_adv.envs import MUJOCO_GAMES
from torchrl_adv.envs.task import SOLVERS
from torchrl_adv.pipelines.score import score_pairing
from torchrl_adv.pipelines.settings import env_option

# game, victim, opponent: the default pairing of each game (its env option, from the registry).
PAIRINGS = tuple((game, env_option(game)["victim"], env_option(game)["opponent"])
                 for game in MUJOCO_GAMES)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zoo-root", default=None, help="local agent-zoo folder")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--solver", default="Newton", choices=[s for s in SOLVERS if s != "PGS"])
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--game", action="append", help="only these games (repeatable)")
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    args = parser.parse_args()
    rows = []
    print(f"{'game':<20}{'opponent vs victim':<16}{'N':>5}  {'PGS':>12}  {args.solver:>12}"
          f"  {'ties PGS/new':>12}  {'z':>5}")
    for game, victim, opponent in PAIRINGS:
        if args.game and game not in args.game:
            continue
        scores = {solver: score_pairing(game, victim, opponent, episodes=args.episodes,
                                        zoo={"root": args.zoo_root}, num_envs=args.num_envs,
                                        seed=args.seed, progress=False,
                                        env_kwargs={"solver": solver})
                  for solver in ("PGS", args.solver)}
        old, new = (scores[s] for s in ("PGS", args.solver))
        difference = new["opponent_win_rate"] - old["opponent_win_rate"]
        z = difference / max(math.hypot(old["opponent_win_se"], new["opponent_win_se"]), 1e-9)
        print(f"{game:<20}{opponent + ' vs ' + victim:<16}{args.episodes:>5}  "
              f"{100 * old['opponent_win_rate']:>5.1f} ± {100 * old['opponent_win_se']:>3.1f}  "
              f"{100 * new['opponent_win_rate']:>5.1f} ± {100 * new['opponent_win_se']:>3.1f}  "
              f"{100 * old['tie_rate']:>5.1f}/{100 * new['tie_rate']:<5.1f}  {z:>5.1f}",
              flush=True)
        rows.append({"game": game, "victim": victim, "opponent": opponent, "z": z,
                     "within_3_se": abs(z) <= 3,
                     **{solver: {k: v for k, v in s.items() if k != "config"}
                        for solver, s in scores.items()}})
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
