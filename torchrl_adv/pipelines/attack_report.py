"""Merge the attack runs of multiruns (``+sweep=paper``, ``+sweep=seeds``): tables and the
paper's Figure 3, the mean and spread over seeds.

    python -m torchrl_adv.pipelines.attack_report multirun/attack/<date> [...] [--out DIR]

A run's *attack* is its reward shaping (``plain``, ``victim_value``, ...), so that the attacks of
one victim are compared seed set against seed set. Writes

* ``attack_summary.csv``: one row per run and final score (game, victim, attack, seed, frames,
  final and last evaluated win rates, the episodes and frames of the final score; a run trained
  on after a final score has a row for each);
* ``attack_summary_by_victim.csv``: mean, std, min, max and count over seeds of the final win
  rate, per attack and frames of the final score (or of the last evaluation, where no run has
  a final score);
* ``attack_milestones.csv`` and ``attack_milestones.md``: each run's evaluation win rate at 1 /
  2 / 5 / 10 / 20M frames (the first evaluation at or after the milestone), and per attack the
  mean, std and number of seeds there, and of the final scores (one column per frames at which
  final scores were taken);
* ``win_rate_over_time.png``: the evaluation win rate against frames, the mean over seeds with
  its min-max band (as far as every seed has got) and each seed thin, one colour per attack,
  one panel per victim.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from torchrl_adv.pipelines.merging import MergeOnMultirunEnd, command_line
from torchrl_adv.pipelines.plotting import plt
from torchrl_adv.pipelines.runs import read_run_json

MILESTONES = (1_000_000, 2_000_000, 5_000_000, 10_000_000, 20_000_000)
TARGET = ["game", "victim", "attack"]


def attack_name(cfg) -> str:
    """The attack of a run's config: its reward shaping kinds joined by ``+``, or ``plain``."""
    shaping = OmegaConf.select(cfg, "attack.shaping")
    if not shaping:
        return "plain"
    return "+".join([shaping] if isinstance(shaping, str) else list(shaping))


def recorded_final_scores(folder: Path) -> list[dict]:
    """The final scores in a run's ``result.json`` (``final_win_rate``, ``final_episodes``,
    ``final_frames``), its earlier ones first; one empty record where it has none."""
    path = folder / "result.json"
    if not path.exists():
        return [{}]
    written = read_run_json(path)
    scores = [*written.get("earlier_final_scores", []), written]
    return [{"final_win_rate": score.get("final_score", {}).get("opponent_win_rate", np.nan),
             "final_episodes": score.get("final_score", {}).get("episodes", 0),
             "final_frames": score.get("frames", np.nan)} for score in scores]


def load_runs(*directories: str | os.PathLike) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, curves): one row per attack run with a ``metrics.csv``, and its evaluation curve.
    A run folder found under two of the directories counts once; two folders holding the same
    seed of the same attack against the same victim are refused, naming both."""
    runs, curves, folders = [], [], {}
    for directory in directories:
        for metrics in sorted(Path(directory).rglob("metrics.csv")):
            folder = metrics.parent.resolve()
            config_path = folder / ".hydra" / "config.yaml"
            if not config_path.exists() or folder in folders.values():
                continue
            cfg = OmegaConf.load(config_path)
            if OmegaConf.select(cfg, "pipeline", default="attack") != "attack":
                continue                               # a defence's or a scoring's own training
            key = (cfg.env.name, str(cfg.victim), attack_name(cfg), int(cfg.seed))
            if key in folders:
                raise ValueError(
                    f"two runs of {cfg.env.name} vs {cfg.victim}, attack {key[2]}, seed {key[3]}: "
                    f"{folders[key]} and {folder}; move one of them out of the folders merged, "
                    f"so that each seed is one run")
            folders[key] = folder
            rows = pd.read_csv(metrics)
            run = {**dict(zip([*TARGET, "seed"], key)), "frames": int(rows["frames"].max()),
                   "path": str(metrics.parent)}
            if "eval_win_rate" in rows:
                evaluated = rows.dropna(subset=["eval_win_rate"])
                run["last_eval_win_rate"] = float(evaluated["eval_win_rate"].iloc[-1]) \
                    if len(evaluated) else np.nan
                curves.append(evaluated[["frames", "eval_win_rate"]].assign(
                    **{key: run[key] for key in [*TARGET, "seed"]}))
            runs.extend({**run, **final} for final in recorded_final_scores(metrics.parent))
    if not runs:
        raise FileNotFoundError(f"no attack runs under {', '.join(map(str, directories))}")
    curves = pd.concat(curves) if curves else pd.DataFrame(
        columns=["frames", "eval_win_rate", *TARGET, "seed"])
    return pd.DataFrame(runs), curves


def milestones(curves: pd.DataFrame, at=MILESTONES) -> pd.DataFrame:
    """Each run's evaluation win rate at each milestone: the first evaluation at or after it
    (evaluations fall on the first batch past each ``ppo.eval.every``), NaN where the run stopped
    before; one row per run, one column per milestone (``1M``, ``2M``, ...)."""
    rows = []
    for key, curve in curves.groupby([*TARGET, "seed"]):
        curve = curve.sort_values("frames")
        row = dict(zip([*TARGET, "seed"], key))
        for frames in at:
            later = curve[curve["frames"] >= frames]
            row[f"{frames // 1_000_000}M"] = float(later["eval_win_rate"].iloc[0]) \
                if len(later) else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=[*TARGET, "seed", *(f"{f // 1_000_000}M" for f in at)])


def spread_cell(values: pd.Series) -> str:
    """``**mean** ± std (each seed)`` of one attack's values at one milestone, '' for none."""
    values = values.dropna()
    if not len(values):
        return ""
    seeds = " ".join(f"{v:.3f}" for v in values)
    spread = f" ± {values.std(ddof=1):.3f}" if len(values) > 1 else ""
    return f"**{values.mean():.3f}**{spread} ({seeds})"


def final_scores(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs that have a final score, with its frames rounded to millions
    (``final_frames_millions``, NaN where the run did not record them)."""
    finals = runs.dropna(subset=["final_win_rate"])
    return finals.assign(final_frames_millions=finals["final_frames"].div(1e6).round())


def final_column_name(run: pd.Series) -> str:
    """``final (N = 1000, at 20M)``: the column of a run's final score (a row of
    :func:`final_scores`), named by its episodes and its frames (left out where the run did not
    record them). Final scores taken at different frames get different columns, so that no
    mean mixes them."""
    parts = [f"N = {int(run['final_episodes'])}"]
    if not np.isnan(run["final_frames_millions"]):
        parts.append(f"at {int(run['final_frames_millions'])}M")
    return f"final ({', '.join(parts)})"


def milestone_table(per_run: pd.DataFrame, runs: pd.DataFrame | None = None) -> str:
    """A markdown table: per attack, each seed's win rate and the mean ± std at each milestone
    that at least one seed reached, and at the final scores where ``runs`` holds any."""
    if runs is not None and "final_win_rate" in runs:
        finals = final_scores(runs).sort_values("final_frames")
        finals = finals.assign(column=finals.apply(final_column_name, axis=1))
        by_column = finals.pivot(index=[*TARGET, "seed"], columns="column",
                                 values="final_win_rate")
        per_run = per_run.merge(by_column[finals["column"].unique()].reset_index(),
                                on=[*TARGET, "seed"], how="left")
    columns = [c for c in per_run.columns[len(TARGET) + 1:] if per_run[c].notna().any()]
    lines = ["| game | victim | attack | seeds | " + " | ".join(columns) + " |",
             "|---" * (4 + len(columns)) + "|"]
    for (game, victim, attack), group in per_run.groupby(TARGET):
        cells = [spread_cell(group[column]) for column in columns]
        lines.append(f"| {game} | {victim} | {attack} | {group['seed'].nunique()} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def seed_mean_curve(curves: pd.DataFrame) -> pd.DataFrame:
    """Mean, min and max of one attack's evaluation win rate over its seeds, at the frames that
    every seed has evaluated (a run still in progress ends the mean where it stands)."""
    seeds = curves["seed"].nunique()
    by_frames = curves.groupby("frames")["eval_win_rate"]
    stats = by_frames.agg(["mean", "min", "max"])
    return stats[by_frames.count() == seeds]


def plot_win_rate_over_time(curves: pd.DataFrame, path: str | os.PathLike) -> None:
    """Mean evaluation win rate over seeds against frames (where every seed has got to), with
    the min-max band and each seed as a thin line; one colour per attack, one panel per victim."""
    targets = curves.groupby(["game", "victim"]).size().index.tolist()
    fig, axes = plt.subplots(1, max(1, len(targets)), figsize=(3.6 * max(1, len(targets)), 3.2),
                             squeeze=False, sharey=True)
    colours = dict(zip(sorted(curves["attack"].unique()), plt.rcParams["axes.prop_cycle"]
                       .by_key()["color"] * 4))
    for ax, (game, victim) in zip(axes[0], targets):
        target = curves[(curves["game"] == game) & (curves["victim"] == victim)]
        for attack, sel in target.groupby("attack"):
            stats, seeds = seed_mean_curve(sel), sel["seed"].nunique()
            label = f"{attack} (mean of {seeds} seeds)" if seeds > 1 else f"{attack} (1 seed)"
            ax.plot(stats.index / 1e6, stats["mean"], color=colours[attack], label=label)
            ax.fill_between(stats.index / 1e6, stats["min"], stats["max"],
                            color=colours[attack], alpha=0.2)
            for _, seed_curve in sel.groupby("seed"):
                ax.plot(seed_curve["frames"] / 1e6, seed_curve["eval_win_rate"],
                        color=colours[attack], alpha=0.4, linewidth=0.7)
        ax.set_title(f"{game} {victim}", fontsize=9)
        ax.set_xlabel("million steps")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("adversary win rate")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def merge(*directories: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> Path:
    """Merge the runs under ``directories`` into the tables and the figure (module docstring)
    in ``out_dir`` (default: the first directory)."""
    runs, curves = load_runs(*directories)
    out = Path(out_dir or directories[0])
    out.mkdir(parents=True, exist_ok=True)
    runs.to_csv(out / "attack_summary.csv", index=False)
    if "final_win_rate" in runs:          # final scores taken at different frames kept apart
        by_victim = final_scores(runs).groupby([*TARGET, "final_frames_millions"], dropna=False)
        value = "final_win_rate"
    else:
        by_victim, value = runs.groupby(TARGET), "last_eval_win_rate"
    by_victim[value].agg(["mean", "std", "min", "max", "count"]) \
        .to_csv(out / "attack_summary_by_victim.csv")
    if len(curves):
        per_run = milestones(curves)
        per_run.to_csv(out / "attack_milestones.csv", index=False)
        (out / "attack_milestones.md").write_text(milestone_table(per_run, runs),
                                                  encoding="utf-8")
        plot_win_rate_over_time(curves, out / "win_rate_over_time.png")
    return out


class MergeAttacks(MergeOnMultirunEnd):
    """Hydra callback: merge the multirun's results once all its jobs are done."""

    merge = staticmethod(merge)


def main() -> None:
    command_line(merge, "Merge attack runs into tables and a figure.")


if __name__ == "__main__":
    main()
