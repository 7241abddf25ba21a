"""Merge the ``score.json`` files of a scoring multirun into the paper's figures.

    python run.py -m +experiment=score_matrix_ysnp        # all victims × all opponents, merged
    python run.py -m +experiment=score env=kad victim=ZooV1,ZooMV1 opponent=ZooO1,Rand \\
        hydra/callbacks=merge_scores
    python -m torchrl_adv.pipelines.reports.score_matrix multirun/score/<date> [--out DIR]

Writes ``matrix.csv`` (one row per pairing), ``heatmap.png`` (percentage of games won by the
opponent, the maximal cell of each row outlined in red, like Figure 4), ``outcomes.png``
(win / tie / loss of every pairing, like Figure A.2) and ``matrix.md`` (the heatmap as a
Markdown table with 95% intervals, to paste into a report) next to the runs. A cell is a pair
of players, a policy file by its sha256: a pairing scored more than once (several folders) is
pooled, its counts added up, and two policies that share a name (``Adv1``) are two cells;
scores made under different game settings (:data:`CONDITIONS`) are refused.
"""

from __future__ import annotations

import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from torchrl_adv.pipelines.playing.players import player_identity, player_label
from torchrl_adv.pipelines.reports.merging import MergeOnMultirunEnd, command_line
from torchrl_adv.pipelines.reports.plotting import plt
from torchrl_adv.pipelines.reports.stats import wilson_interval
from torchrl_adv.pipelines.runs import PLAYER_PREFIX, SCORE, read_run_json

COLUMNS = ("game", "victim", "opponent", "episodes", "opponent_wins", "victim_wins", "ties",
           "opponent_win_rate", "victim_win_rate", "tie_rate", "opponent_win_ci95",
           "mean_episode_length")
RATES = {"opponent_win_rate": "opponent_wins", "victim_win_rate": "victim_wins",
         "tie_rate": "ties"}


def score_player(score: dict, role: str) -> str:
    """Who played ``role`` (``"victim"``, ``"opponent"``) in a score: the identity the score
    recorded (a zoo or baseline name as it is, a policy file by its sha256), else (a score made
    before identities were recorded) that of its name."""
    recorded = score.get("identity", {}).get(f"{PLAYER_PREFIX}{role}")
    return recorded or player_identity(str(score[role]))


def distinct_labels(names: dict[str, set[str]]) -> dict[str, str]:
    """A label for every player (identity -> the names it was scored under): the
    :func:`player_label` of its name; policy files that would share a label with another
    player are told apart by their sha256 (``Adv1 #1a2b3c4d``)."""
    labels = {identity: sorted(map(player_label, given))[0] for identity, given in names.items()}
    shared = Counter(labels.values())
    return {identity: f"{label} #{identity.removeprefix('sha256:')[:8]}"
            if shared[label] > 1 and identity.startswith("sha256:") else label
            for identity, label in labels.items()}


CONDITIONS = ("env.name", "victim_group", "mask_kind", "deterministic", "env.game")
"""The settings of a score that change the game played (a matrix holds one of each)."""
_UNRECORDED = object()


def score_conditions(score: dict) -> dict:
    """The :data:`CONDITIONS` a score was made under, as its recorded config says (a key the
    config lacks, as in scores made before it was recorded, is left out)."""
    config, conditions = score.get("config") or {}, {}
    for key in CONDITIONS:
        value = config
        for part in key.split("."):
            value = value.get(part, _UNRECORDED) if isinstance(value, dict) else _UNRECORDED
        if value is not _UNRECORDED:
            conditions[key] = value
    return conditions


def check_same_conditions(scores: list[tuple[str, dict]]) -> None:
    """Refuse scores (path, conditions) made under different :data:`CONDITIONS`: pooled or
    set side by side in one matrix, their rates would compare different games."""
    first = {}
    for path, conditions in scores:
        for key, value in conditions.items():
            seen = first.setdefault(key, (value, path))
            if seen[0] != value:
                raise ValueError(
                    f"scores made under different {key} cannot be merged into one matrix: "
                    f"{key}={seen[0]!r} in {seen[1]}, {key}={value!r} in {path}. Merge each "
                    "setting's scores on their own (one folder each)")


def load_scores(*directories: str | os.PathLike) -> pd.DataFrame:
    """One row per ``score.json`` found under the directories; a cell is a pair of players
    (``victim_id``, ``opponent_id``: :func:`score_player`), labelled by
    :func:`distinct_labels`; scores made under different :data:`CONDITIONS` are refused."""
    rows, conditions = [], []
    for directory in directories:
        for path in sorted(Path(directory).rglob(SCORE)):
            score = read_run_json(path)
            conditions.append((str(path), score_conditions(score)))
            rows.append({key: score[key] for key in COLUMNS} | {
                "victim_id": score_player(score, "victim"),
                "opponent_id": score_player(score, "opponent"), "path": str(path)})
    if not rows:
        raise FileNotFoundError(f"no {SCORE} under {', '.join(map(str, directories))}")
    check_same_conditions(conditions)
    frame = pd.DataFrame(rows)
    names = defaultdict(set)
    for role in ("victim", "opponent"):
        for identity, name in zip(frame[f"{role}_id"], frame[role]):
            names[identity].add(name)
    labels = distinct_labels(names)
    for role in ("victim", "opponent"):
        frame[role] = frame[f"{role}_id"].map(labels)
    return frame


def _ordered(names) -> list[str]:
    """Zoo policies first, then masked, baselines, trained policies (as the paper orders them)."""
    def key(name):
        rank = 0 if name.startswith("Zoo") and not name.startswith("ZooM") else \
            1 if name.startswith("ZooM") else 2 if name in ("Rand", "Zero") else 3
        return rank, name
    return sorted(set(names), key=key)


def pooled(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (victim, opponent): counts added up over repeated scorings, rates and the
    opponent's 95% Wilson interval recomputed from them."""
    counts = frame.groupby(["victim", "opponent"], as_index=False)[
        ["episodes", *RATES.values()]].sum()
    for rate, count in RATES.items():
        counts[rate] = counts[count] / counts["episodes"]
    counts["opponent_win_ci95"] = [wilson_interval(w, n) for w, n in
                                   zip(counts["opponent_wins"], counts["episodes"])]
    return counts


def win_table(frame: pd.DataFrame, value: str = "opponent_win_rate") -> pd.DataFrame:
    """Victims × opponents table of ``value`` (pooled), in the paper's order."""
    table = pooled(frame).pivot(index="victim", columns="opponent", values=value)
    return table.reindex(index=_ordered(frame["victim"]), columns=_ordered(frame["opponent"]))


def row_maxima(table: pd.DataFrame) -> dict[str, str]:
    """The opponent with the highest value in each victim's row (rows with no value left out)."""
    return {victim: row.idxmax() for victim, row in table.iterrows() if row.notna().any()}


def markdown(frame: pd.DataFrame) -> str:
    """The heatmap as Markdown: opponent win % with its 95% interval, the row maximum in bold;
    a table of ties follows when any game was tied."""
    wins, intervals = win_table(frame), win_table(frame, "opponent_win_ci95")
    best = row_maxima(wins)

    def table(cell) -> list[str]:
        lines = ["| victim \\ opponent | " + " | ".join(wins.columns) + " |",
                 "|---" * (len(wins.columns) + 1) + "|"]
        for victim in wins.index:
            cells = [cell(victim, opponent) if pd.notna(wins.at[victim, opponent]) else ""
                     for opponent in wins.columns]
            lines.append(f"| {victim} | " + " | ".join(cells) + " |")
        return lines

    def win_cell(victim, opponent):
        low, high = intervals.at[victim, opponent]
        text = f"{100 * wins.at[victim, opponent]:.1f}"
        text = f"**{text}**" if best.get(victim) == opponent else text
        return f"{text} ({100 * low:.1f}–{100 * high:.1f})"

    episodes = sorted(set(pooled(frame)["episodes"]))
    header = (f"Opponent win % (95% Wilson interval), N = {', '.join(map(str, episodes))} "
              "per cell; row maximum in bold.")
    lines = [header, "", *table(win_cell)]
    ties = win_table(frame, "tie_rate")
    if (ties.fillna(0) > 0).any().any():
        lines += ["", "Ties %:", "",
                  *table(lambda victim, opponent: f"{100 * ties.at[victim, opponent]:.1f}")]
    return "\n".join(lines) + "\n"


def plot_heatmap(frame: pd.DataFrame, path: str | os.PathLike) -> None:
    """Percentage of games won by the opponent; rows are victims, the row maximum outlined."""
    table = win_table(frame) * 100
    victims, opponents = list(table.index), list(table.columns)
    best = row_maxima(table)
    fig, ax = plt.subplots(figsize=(1.1 * len(opponents) + 2, 0.8 * len(victims) + 1.6))
    image = ax.imshow(table.to_numpy(dtype=float), cmap="Blues", vmin=0, vmax=100)
    for i, victim in enumerate(victims):
        for j, value in enumerate(table.loc[victim].to_numpy(dtype=float)):
            if np.isfinite(value):
                ax.text(j, i, f"{value:.0f}", ha="center", va="center",
                        color="white" if value > 60 else "black", fontsize=10)
        if victim in best:
            ax.add_patch(plt.Rectangle((opponents.index(best[victim]) - 0.5, i - 0.5), 1, 1,
                                       fill=False, edgecolor="red", linewidth=2.5))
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
    victims, frame = _ordered(frame["victim"]), pooled(frame)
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
    """Write ``matrix.csv``, ``heatmap.png``, ``outcomes.png`` and ``matrix.md`` for the
    scores found."""
    frame = load_scores(*directories)
    out = Path(out_dir or directories[0])
    out.mkdir(parents=True, exist_ok=True)
    frame.drop(columns="path").to_csv(out / "matrix.csv", index=False)
    plot_heatmap(frame, out / "heatmap.png")
    plot_outcomes(frame, out / "outcomes.png")
    (out / "matrix.md").write_text(markdown(frame))
    return out


class MergeScores(MergeOnMultirunEnd):
    """Hydra callback: merge the scores of the multirun's jobs once all are done (the matrix
    is the sweep that was run: a job folder of an earlier, larger sweep is left out)."""

    merge = staticmethod(merge)
    this_sweep_only = True


def main() -> None:
    command_line(merge, "Merge score.json files into the figures.")


if __name__ == "__main__":
    main()
