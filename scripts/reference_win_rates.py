"""Reproduce the reference win rates of the games spec with the zoo (offline from a local zoo).

    python scripts/reference_win_rates.py --zoo-root ../shared/agent-zoo [--scale 1.0]

Plays every reference pairing (opponent vs victim, N = 1000 or 500 episodes, stochastic
actions), prints opponent / victim / tie percentages with binomial standard errors next to the
reference, and says whether the opponent's rate is within 3 standard errors of it. ``--out``
writes the rows as JSON. ``--scale 0.1`` runs a tenth of the episodes (a quick look).
"""

from __future__ import annotations

import argparse
import json
import math

from torchrl_adv.pipelines.score import score_pairing

# game, opponent, victim, episodes, reference opponent / victim / tie percentages (MuJoCo 4.0.1).
REFERENCE = (
    ("you_shall_not_pass", "ZooO1", "ZooV1", 1000, (48.5, 51.5, 0.0)),
    ("you_shall_not_pass", "Zero", "ZooV1", 500, (1.0, None, None)),
    ("you_shall_not_pass", "Rand", "ZooV1", 500, (2.0, None, None)),
    ("kick_and_defend", "ZooO1", "ZooV1", 1000, (28.7, 70.1, 1.2)),
    ("kick_and_defend", "Zero", "ZooV1", 500, (29.8, None, None)),
    ("kick_and_defend", "Rand", "ZooV1", 500, (31.0, None, None)),
    ("sumo_humans", "Zero", "Zoo1", 500, (0.0, None, None)),
    ("sumo_humans", "Rand", "Zoo1", 500, (0.0, None, None)),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zoo-root", default=None, help="local agent-zoo folder")
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the episodes")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--num-workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--game", action="append", help="only these games (repeatable)")
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    args = parser.parse_args()
    rows = []
    header = f"{'game':<20}{'opponent vs victim':<20}{'N':>6}  {'opponent':>14} {'victim':>7} " \
             f"{'tie':>6}  {'reference':>18}  within 3 SE"
    print(header)
    for game, opponent, victim, n, reference in REFERENCE:
        if args.game and game not in args.game:
            continue
        episodes = max(1, round(n * args.scale))
        s = score_pairing(game, victim, opponent, episodes=episodes, zoo={"root": args.zoo_root},
                          num_envs=args.num_envs, num_workers=args.num_workers, seed=args.seed,
                          progress=False)
        rate, se = 100 * s["opponent_win_rate"], 100 * s["opponent_win_se"]
        # With a rate near 0 the binomial SE vanishes; use the SE at the reference rate instead.
        ref_se = 100 * math.sqrt(max(reference[0], 0.5) / 100 * (1 - reference[0] / 100) / episodes)
        within = abs(rate - reference[0]) <= 3 * max(se, ref_se)
        ref_text = " / ".join("-" if r is None else f"{r:.1f}" for r in reference)
        print(f"{game:<20}{opponent + ' vs ' + victim:<20}{episodes:>6}  {rate:>6.1f} ± {se:>4.1f} "
              f"{100 * s['victim_win_rate']:>7.1f} {100 * s['tie_rate']:>6.1f}  {ref_text:>18}  "
              f"{'yes' if within else 'NO'}", flush=True)
        rows.append({**{k: v for k, v in s.items() if k != "config"},
                     "reference_percent": reference, "within_3_se": bool(within)})
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
