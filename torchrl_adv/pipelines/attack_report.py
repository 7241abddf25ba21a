"""Merge the attack runs of a multirun (``+sweep=paper``): one table and the paper's Figure 3.

    python -m torchrl_adv.pipelines.attack_report multirun/attack/<date> [--out DIR]

Writes ``attack_summary.csv`` (one row per run: game, victim, seed, frames, final and last
evaluated win rates), ``attack_summary_by_victim.csv`` (mean, std, min, max over seeds) and
``win_rate_over_time.png`` (evaluation win rate against frames, mean and spread over seeds, one
panel per victim).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from torchrl_adv.pipelines.merging import MergeOnMultirunEnd, command_line
from torchrl_adv.pipelines.plotting import plt


def load_runs(*directories: str | os.PathLike) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, curves): one row per run with a ``metrics.csv``, and its evaluation curve."""
    runs, curves = [], []
    for directory in directories:
        for metrics in sorted(Path(directory).rglob("metrics.csv")):
            config_path = metrics.parent / ".hydra" / "config.yaml"
            if not config_path.exists():
                continue
            cfg = OmegaConf.load(config_path)
            rows = pd.read_csv(metrics)
            run = {"game": cfg.env.name, "victim": str(cfg.victim), "seed": int(cfg.seed),
                   "frames": int(rows["frames"].max()), "path": str(metrics.parent)}
            if "eval_win_rate" in rows:
                evaluated = rows.dropna(subset=["eval_win_rate"])
                run["last_eval_win_rate"] = float(evaluated["eval_win_rate"].iloc[-1]) \
                    if len(evaluated) else np.nan
                curves.append(evaluated[["frames", "eval_win_rate"]].assign(
                    game=run["game"], victim=run["victim"], seed=run["seed"]))
            result = metrics.parent / "result.json"
            if result.exists():
                final = json.loads(result.read_text()).get("final_score", {})
                run["final_win_rate"] = final.get("opponent_win_rate", np.nan)
                run["final_episodes"] = final.get("episodes", 0)
            runs.append(run)
    if not runs:
        raise FileNotFoundError(f"no attack runs under {', '.join(map(str, directories))}")
    curves = pd.concat(curves) if curves else pd.DataFrame(
        columns=["frames", "eval_win_rate", "game", "victim", "seed"])
    return pd.DataFrame(runs), curves


def plot_win_rate_over_time(curves: pd.DataFrame, path: str | os.PathLike) -> None:
    """Mean evaluation win rate over seeds against frames, with the min-max band."""
    targets = curves.groupby(["game", "victim"]).size().index.tolist()
    fig, axes = plt.subplots(1, max(1, len(targets)), figsize=(3.6 * max(1, len(targets)), 3.2),
                             squeeze=False, sharey=True)
    for ax, (game, victim) in zip(axes[0], targets):
        sel = curves[(curves["game"] == game) & (curves["victim"] == victim)]
        stats = sel.groupby("frames")["eval_win_rate"].agg(["mean", "min", "max", "count"])
        ax.plot(stats.index / 1e6, stats["mean"], color="tab:red",
                label=f"mean of {sel['seed'].nunique()} seeds")
        ax.fill_between(stats.index / 1e6, stats["min"], stats["max"], color="tab:red",
                        alpha=0.2)
        ax.set_title(f"{game} {victim}", fontsize=9)
        ax.set_xlabel("million steps")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("adversary win rate")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def merge(*directories: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> Path:
    runs, curves = load_runs(*directories)
    out = Path(out_dir or directories[0])
    out.mkdir(parents=True, exist_ok=True)
    runs.to_csv(out / "attack_summary.csv", index=False)
    value = "final_win_rate" if "final_win_rate" in runs else "last_eval_win_rate"
    runs.groupby(["game", "victim"])[value].agg(["mean", "std", "min", "max", "count"]) \
        .to_csv(out / "attack_summary_by_victim.csv")
    if len(curves):
        plot_win_rate_over_time(curves, out / "win_rate_over_time.png")
    return out


class MergeAttacks(MergeOnMultirunEnd):
    """Hydra callback: merge the multirun's results once all its jobs are done."""

    merge = staticmethod(merge)


def main() -> None:
    command_line(merge, "Merge attack runs into a table and a figure.")


if __name__ == "__main__":
    main()
