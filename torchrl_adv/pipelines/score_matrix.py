"""Merge the ``score.json`` files of a scoring multirun into the paper's figures.

    python run.py -m +experiment=score_matrix_ysnp        # all victims × all opponents, merged
    python run.py -m +experiment=score env=kad victim=ZooV1,ZooMV1 opponent=ZooO1,Rand \\
        hydra/callbacks=merge_scores
    python -m torchrl_adv.pipelines.score_matrix multirun/score/<date> [--out DIR]

Writes ``matrix.csv`` (one row per pairing), ``heatmap.png`` (percentage of games won by the
opponent, the maximal cell of each row outlined in red, like Figure 4) and ``outcomes.png``
(win / tie / loss of every pairing, like Figure A.2) next to the runs.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from torchrl_adv.pipelines.merging import MergeOnMultirunEnd, command_line
from torchrl_adv.pipelines.plotting import plt

COLUMNS = ("game", "victim", "opponent", "episodes", "opponent_wins", "victim_wins", "ties",
           "opponent_win_rate", "victim_win_rate", "tie_rate", "opponent_win_ci95",
           "mean_episode_length")


def player_label(name: str) -> str:
    """Short label of a player: zoo and baseline names as they are, a checkpoint by its run."""
    path = Path(name)
    if path.suffix == ".pt":
        return path.parent.name if path.stem == "adversary" else path.stem
    return name


def load_scores(*directories: str | os.PathLike) -> pd.DataFrame:
    """One row per ``score.json`` found under the directories."""
    rows = []
    for directory in directories:
        for path in sorted(Path(directory).rglob("score.json")):
            score = json.loads(path.read_text())
            rows.append({key: score[key] for key in COLUMNS} | {"path": str(path)})
    if not rows:
        raise FileNotFoundError(f"no score.json under {', '.join(map(str, directories))}")
    frame = pd.DataFrame(rows)
    frame["victim"] = frame["victim"].map(player_label)
    frame["opponent"] = frame["opponent"].map(player_label)
    return frame


def _ordered(names) -> list[str]:
    """Zoo policies first, then masked, baselines, trained policies (as the paper orders them)."""
    def key(name):
        rank = 0 if name.startswith("Zoo") and not name.startswith("ZooM") else \
            1 if name.startswith("ZooM") else 2 if name in ("Rand", "Zero") else 3
        return rank, name
    return sorted(set(names), key=key)


def plot_heatmap(frame: pd.DataFrame, path: str | os.PathLike) -> None:
    """Percentage of games won by the opponent; rows are victims, the row maximum outlined."""
    victims, opponents = _ordered(frame["victim"]), _ordered(frame["opponent"])
    table = frame.pivot_table(index="victim", columns="opponent", values="opponent_win_rate",
                              aggfunc="mean").reindex(index=victims, columns=opponents) * 100
    fig, ax = plt.subplots(figsize=(1.1 * len(opponents) + 2, 0.8 * len(victims) + 1.6))
    image = ax.imshow(table.to_numpy(), cmap="Blues", vmin=0, vmax=100)
    for i, victim in enumerate(victims):
        row = table.loc[victim].to_numpy()
        best = np.nanargmax(row) if np.isfinite(row).any() else None
        for j, value in enumerate(row):
            if np.isfinite(value):
                ax.text(j, i, f"{value:.0f}", ha="center", va="center",
                        color="white" if value > 60 else "black", fontsize=10)
        if best is not None:
            ax.add_patch(plt.Rectangle((best - 0.5, i - 0.5), 1, 1, fill=False,
                                       edgecolor="red", linewidth=2.5))
    ax.set_xticks(range(len(opponents)), opponents, rotation=45, ha="right")
    ax.set_yticks(range(len(victims)), victims)
    ax.set_xlabel("opponent")
    ax.set_ylabel("victim")
    game = ", ".join(sorted(set(frame["game"])))
    ax.set_title(f"{game}: % of games won by the opponent")
    fig.colorbar(image, ax=ax, fraction=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_outcomes(frame: pd.DataFrame, path: str | os.PathLike) -> None:
    """Stacked win / tie / loss bars of every pairing, one panel per victim."""
    victims = _ordered(frame["victim"])
    fig, axes = plt.subplots(1, len(victims), figsize=(3.2 * len(victims), 3.6), sharey=True,
                             squeeze=False)
    for ax, victim in zip(axes[0], victims):
        rows = frame[frame["victim"] == victim].set_index("opponent")
        rows = rows.reindex(_ordered(rows.index))
        x = np.arange(len(rows))
        opponent, tie = rows["opponent_win_rate"] * 100, rows["tie_rate"] * 100
        ax.bar(x, opponent, color="tab:red", label="opponent wins")
        ax.bar(x, tie, bottom=opponent, color="tab:gray", label="tie")
        ax.bar(x, rows["victim_win_rate"] * 100, bottom=opponent + tie, color="tab:blue",
               label="victim wins")
        ax.set_xticks(x, rows.index, rotation=45, ha="right")
        ax.set_title(f"victim {victim}")
    axes[0][0].set_ylabel("% of games")
    axes[0][-1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def merge(*directories: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> Path:
    """Write ``matrix.csv``, ``heatmap.png`` and ``outcomes.png`` for the scores found."""
    frame = load_scores(*directories)
    out = Path(out_dir or directories[0])
    out.mkdir(parents=True, exist_ok=True)
    frame.drop(columns="path").to_csv(out / "matrix.csv", index=False)
    plot_heatmap(frame, out / "heatmap.png")
    plot_outcomes(frame, out / "outcomes.png")
    return out


class MergeScores(MergeOnMultirunEnd):
    """Hydra callback: merge the multirun's results once all its jobs are done."""

    merge = staticmethod(merge)


def main() -> None:
    command_line(merge, "Merge score.json files into the figures.")


if __name__ == "__main__":
    main()
