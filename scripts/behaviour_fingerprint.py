"""Fingerprints of what the pipelines compute, to show that a refactor changed no behaviour:
the sha256 of a seeded smoke attack's adversary weights and of its ``metrics.csv`` (its
timing column left out), and of a seeded N = 50 score of each game's paper pairing.

    python scripts/behaviour_fingerprint.py --repo <checkout before> > before.json
    python scripts/behaviour_fingerprint.py --repo <checkout after> > after.json

Each run happens in a temporary folder with ``env.num_workers=1`` (one process: the same
episodes whatever the machine's load). Equal fingerprints: the same weights, the same
training curve, the same games won.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

GAMES = ("kad", "ysnp", "sumo_humans", "sumo_ants")
TIMING = ("fps",)


def run(repo: Path, overrides: list[str], zoo_root: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(repo), "WANDB_MODE": "disabled"}
    subprocess.run([sys.executable, str(repo / "run.py"), *overrides, f"zoo.root={zoo_root}",
                    "progress=false", "wandb.mode=disabled", "env.num_workers=1"],
                   cwd=repo, env=env, check=True, capture_output=True)


def weights_digest(path: Path) -> str:
    import torch

    state = torch.load(path, weights_only=True, map_location="cpu")
    state = state.get("state_dict", state) if isinstance(state, dict) else state
    digest = hashlib.sha256()
    for key in sorted(k for k, v in state.items() if torch.is_tensor(v)):
        digest.update(key.encode())
        digest.update(state[key].detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


def metrics_digest(path: Path) -> str:
    with path.open() as f:
        rows = [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(f)]
    return hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()


def fingerprint(repo: Path, zoo_root: Path) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        attack = Path(tmp) / "attack"
        run(repo, ["+experiment=attack_kad", "ppo=smoke", "seed=0", "env.num_envs=8",
                   f"hydra.run.dir={attack}"], zoo_root)
        out["attack_kad_smoke"] = {"adversary.pt": weights_digest(attack / "adversary.pt"),
                                   "metrics.csv": metrics_digest(attack / "metrics.csv")}
        for game in GAMES:
            folder = Path(tmp) / f"score_{game}"
            run(repo, ["+experiment=score", f"env={game}", "episodes=50", "seed=0",
                       "env.num_envs=10", f"hydra.run.dir={folder}"], zoo_root)
            score = json.loads((folder / "score.json").read_text())
            counts = {k: score[k] for k in ("victim_wins", "opponent_wins", "ties",
                                            "mean_episode_length")}
            out[f"score_{game}_N50"] = {**counts, "sha256": hashlib.sha256(
                json.dumps(counts, sort_keys=True).encode()).hexdigest()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parent.parent)
    parser.add_argument("--zoo-root", type=Path,
                        default=Path(__file__).resolve().parent.parent.parent / "shared"
                        / "agent-zoo")
    args = parser.parse_args()
    print(json.dumps(fingerprint(args.repo.resolve(), args.zoo_root.resolve()), indent=2))


if __name__ == "__main__":
    main()
