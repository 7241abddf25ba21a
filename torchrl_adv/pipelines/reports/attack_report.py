"""Merge the attack runs of multiruns (``+sweep=paper``, ``+sweep=seeds``): tables and the
paper's Figure 3, the mean and spread over seeds.

    python -m torchrl_adv.pipelines.reports.attack_report multirun/attack/<date> [...] [--out DIR]

A run's *attack* is its recipe (``plain``, ``victim_value``, ``gym_compete+return_std``, ...:
:func:`attack_name`), so that the attacks of one victim are compared seed set against seed set.
Writes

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
* ``attack_by_victim.md`` / ``.csv``: per victim and attack, the seeds started, the mean ± std
  over all of them at 5 / 10 / 20M, the seed the paper would pick (:func:`picked_seeds`) with its
  final score and 95% interval, and, given score matrices (``--baselines``), the victim's best
  Zoo opponent and whether the picked seed beats it;
* with ``--control ATTACK``, ``attack_screening.md`` / ``.csv``: per victim, every attack's
  mean ± std over seeds at 1 / 2 / 5M and its difference to the control attack of that victim
  in standard errors (Welch's: the difference of the means over the root of the summed squared
  standard errors of the two means);
* ``win_rate_over_time.png``: the evaluation win rate against frames, the mean over seeds with
  its min-max band (as far as every seed has got) and each seed thin, one colour per attack,
  one panel per victim, with the victim's best Zoo opponent, Rand and Zero as horizontal lines
  where score matrices are given;
* with ``--publish LIBRARY``, each victim's picked seed published in the policy library as
  ``<game>/Adv<i>.pt`` for victim i (:func:`publish_picked`), and ``published.csv`` saying what
  was published and what was left as it was.

    python -m torchrl_adv.pipelines.reports.attack_report results/runs/seeds_* \\
        --baselines results/score_matrix/*/matrix.csv --out results/attacks
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from torchrl_adv.modules.networks import INIT_STD, OBS_CLIP
from torchrl_adv.pipelines.playing.matches import publish_policy
from torchrl_adv.pipelines.playing.players import file_digest, library_path
from torchrl_adv.pipelines.reports.merging import MergeOnMultirunEnd, command_line
from torchrl_adv.pipelines.reports.plotting import plt
from torchrl_adv.pipelines.runs import RESULT, read_run_json

log = logging.getLogger(__name__)

MILESTONES = (1_000_000, 2_000_000, 5_000_000, 10_000_000, 20_000_000)
TARGET = ["game", "victim", "attack"]
SCREEN_MILESTONES = ("1M", "2M", "5M")
PICK_WINDOW = 50     # batches: the original code's highest_win_rate.py, --episode-window 50
BASELINES = ("Rand", "Zero")
FINAL_COLUMNS = ("final_win_rate", "final_ci_low", "final_ci_high", "final_episodes",
                 "final_frames")


def attack_name(cfg) -> str:
    """The attack of a run's config: its reward shaping kinds, then the recipe settings it
    changes (``gym_compete``, ``return_std``, ``obs_clip10``, ``obs_norm_step``, ``init_std0.2``,
    ``anneal_lr``, ``mixture(ZooSV1,ZooDV1)p0.5``), joined by ``+``; ``plain`` for none."""
    shaping = OmegaConf.select(cfg, "attack.shaping") or []
    parts = [shaping] if isinstance(shaping, str) else list(shaping)
    if OmegaConf.select(cfg, "attack.reward", default="outcome") != "outcome":
        parts.append(str(OmegaConf.select(cfg, "attack.reward")))
    if OmegaConf.select(cfg, "ppo.loss.reward_norm", default="none") != "none":
        parts.append(str(OmegaConf.select(cfg, "ppo.loss.reward_norm")))
    obs_clip = OmegaConf.select(cfg, "ppo.model.obs_clip", default=OBS_CLIP)
    if obs_clip != OBS_CLIP:
        parts.append(f"obs_clip{obs_clip:g}")
    if OmegaConf.select(cfg, "ppo.model.obs_norm_update", default="batch") != "batch":
        parts.append(f"obs_norm_{OmegaConf.select(cfg, 'ppo.model.obs_norm_update')}")
    init_std = OmegaConf.select(cfg, "ppo.model.init_std", default=INIT_STD)
    if init_std != INIT_STD:
        parts.append(f"init_std{init_std:g}")
    if OmegaConf.select(cfg, "ppo.optim.anneal_lr", default=False):
        parts.append("anneal_lr")
    mixture = OmegaConf.select(cfg, "attack.victim_mixture")
    if mixture:
        probability = OmegaConf.select(cfg, "attack.victim_mixture_probability", default=0.5)
        parts.append(f"mixture({','.join(map(str, mixture))})p{probability:g}")
    return "+".join(parts) if parts else "plain"


def recorded_final_scores(folder: Path) -> list[dict]:
    """The final scores in a run's ``result.json`` (a record of :data:`FINAL_COLUMNS` each),
    its earlier ones first; one empty record where it has none."""
    path = folder / RESULT
    if not path.exists():
        return [{}]
    written = read_run_json(path)
    scores = [*written.get("earlier_final_scores", []), written]
    records = []
    for score in scores:
        final = score.get("final_score", {})
        low, high = final.get("opponent_win_ci95", (np.nan, np.nan))
        records.append({"final_win_rate": final.get("opponent_win_rate", np.nan),
                        "final_ci_low": low, "final_ci_high": high,
                        "final_episodes": final.get("episodes", 0),
                        "final_frames": score.get("frames", np.nan)})
    return records


def end_training_win_rate(rows: pd.DataFrame, window: int = PICK_WINDOW) -> float:
    """The training win rate at the end of a run, as the paper picks its seeds: the mean of
    ``train_win_rate`` over the last ``window`` batches that finished an episode (NaN where
    none did)."""
    if "train_win_rate" not in rows:
        return np.nan
    logged = rows["train_win_rate"].dropna()
    return float(logged.iloc[-window:].mean()) if len(logged) else np.nan


def load_runs(*directories: str | os.PathLike,
              window: int = PICK_WINDOW) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, curves): one row per attack run with a ``metrics.csv`` (and per final score), with
    its training win rate at the end (:func:`end_training_win_rate` over ``window`` batches), and
    its evaluation curve. A run folder found under two of the directories counts once; two
    folders holding the same seed of the same attack against the same victim are refused,
    naming both."""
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
                   "end_train_win_rate": end_training_win_rate(rows, window),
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
        # reduce: a Series even when no run has a final score (ppo.eval.final_episodes=0)
        finals = finals.assign(column=finals.apply(final_column_name, axis=1,
                                                   result_type="reduce"))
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


def picked_seeds(runs: pd.DataFrame) -> pd.DataFrame:
    """The seed the paper reports for each victim and attack: of the seeds trained furthest
    (within 1% of the most frames: the paper picks among runs of one length, not a run just
    started), the one with the highest training win rate at the end (``end_train_win_rate``;
    the lower seed on a tie), with its latest final score (NaN where it has none yet). One row
    per game, victim and attack."""
    missing = [column for column in FINAL_COLUMNS if column not in runs]
    runs = runs.assign(**dict.fromkeys(missing, np.nan))     # no run has a final score yet
    latest = runs.sort_values("final_frames", na_position="first") \
        .groupby([*TARGET, "seed"], as_index=False).last()
    furthest = latest.groupby(TARGET)["frames"].transform("max")
    latest = latest[latest["frames"] >= 0.99 * furthest]
    ranked = latest.sort_values(["end_train_win_rate", "seed"], ascending=[False, True],
                                na_position="last")
    return ranked.groupby(TARGET, as_index=False).first()


def screening_table(per_run: pd.DataFrame, control: str,
                    at: tuple[str, ...] = SCREEN_MILESTONES) -> pd.DataFrame:
    """Per victim and attack, at each milestone ``at``: the mean, std and number of seeds, and
    the difference of the mean to the ``control`` attack's in standard errors (``<m>_se_diff``:
    Welch's, NaN where either side has fewer than two seeds there). Victims without the
    control attack are left out."""
    stats = per_run.groupby(TARGET)[list(at)].agg(["mean", "std", "count"])
    stats.columns = [f"{m}_{'n' if stat == 'count' else stat}" for m, stat in stats.columns]
    table = per_run.groupby(TARGET)["seed"].nunique().rename("seeds").reset_index() \
        .merge(stats.reset_index(), on=TARGET)
    columns = list(table.columns)
    versus = table.merge(table[table["attack"] == control].drop(columns=["attack", "seeds"]),
                         on=["game", "victim"], suffixes=("", "_control"))
    for m in at:
        se = np.sqrt(versus[f"{m}_std"] ** 2 / versus[f"{m}_n"]
                     + versus[f"{m}_std_control"] ** 2 / versus[f"{m}_n_control"])
        diff = (versus[f"{m}_mean"] - versus[f"{m}_mean_control"]) / se.where(se > 0)
        versus[f"{m}_se_diff"] = diff.where(versus["attack"] != control)
    order = [*columns[:4], *(f"{m}_{c}" for m in at for c in ("mean", "std", "n", "se_diff"))]
    return versus[order]


def mean_std_cell(mean: float, std: float, count: int) -> str:
    """``mean ± std (seeds)`` (no std for one seed), '' for none."""
    if not count:
        return ""
    spread = f" ± {std:.3f}" if count > 1 else ""
    return f"{mean:.3f}{spread} ({count})"


def screening_markdown(table: pd.DataFrame, control: str,
                       at: tuple[str, ...] = SCREEN_MILESTONES) -> str:
    """:func:`screening_table` as markdown: ``mean ± std (seeds)`` and, beside an attack that
    is not the control, its difference to it in standard errors."""
    def cell(row, milestone):
        text = mean_std_cell(row[f"{milestone}_mean"], row[f"{milestone}_std"],
                             row[f"{milestone}_n"])
        diff = row[f"{milestone}_se_diff"]
        if not text:
            return ""
        if row["attack"] == control:
            return f"{text}, control"
        return text if np.isnan(diff) else f"{text}, {diff:+.1f} SE"

    lines = [f"Evaluation win rate, mean ± std over seeds (seeds there); beside each attack its "
             f"difference to the control ({control}) in standard errors.", "",
             "| game | victim | attack | seeds | " + " | ".join(at) + " |",
             "|---" * (4 + len(at)) + "|"]
    for _, row in table.iterrows():
        lines.append(f"| {row['game']} | {row['victim']} | {row['attack']} | {row['seeds']} | "
                     + " | ".join(cell(row, m) for m in at) + " |")
    return "\n".join(lines) + "\n"


def load_baselines(*matrices: str | os.PathLike) -> pd.DataFrame:
    """Each victim's baselines from score matrices (``matrix.csv``): its best Zoo opponent (name
    and win rate) and the win rates of Rand and Zero. One row per game and victim."""
    cells = pd.concat([pd.read_csv(path) for path in matrices], ignore_index=True)
    rows = []
    for (game, victim), cell in cells.groupby(["game", "victim"]):
        row = {"game": game, "victim": victim, "best_zoo": None, "best_zoo_win_rate": np.nan}
        zoo = cell[cell["opponent"].str.match(r"Zoo(?!M)")]
        if len(zoo):
            best = zoo.loc[zoo["opponent_win_rate"].idxmax()]
            row.update(best_zoo=best["opponent"], best_zoo_win_rate=best["opponent_win_rate"])
        for name in BASELINES:
            rate = cell.loc[cell["opponent"] == name, "opponent_win_rate"]
            row[f"{name}_win_rate"] = float(rate.iloc[0]) if len(rate) else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=["game", "victim", "best_zoo", "best_zoo_win_rate",
                                       *(f"{name}_win_rate" for name in BASELINES)])


def beats(low: float, high: float, rate: float) -> str:
    """Whether a score with 95% interval [low, high] beats a baseline's ``rate``: ``yes``,
    ``no``, ``within CI``, or '' where either is missing."""
    if np.isnan(low) or np.isnan(rate):
        return ""
    return "yes" if low > rate else "no" if high < rate else "within CI"


def victim_table(runs: pd.DataFrame, per_run: pd.DataFrame,
                 baselines: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per game, victim and attack: the seeds started, the mean, std and count of the evaluation
    win rate at 5 / 10 / 20M over all of them, the picked seed (:func:`picked_seeds`) with its
    training win rate, final score and interval, and the victim's best Zoo opponent with
    :func:`beats`."""
    table = runs.groupby(TARGET)["seed"].nunique().rename("seeds").reset_index()
    for milestone in ("5M", "10M", "20M"):
        stats = per_run.groupby(TARGET)[milestone].agg(["mean", "std", "count"])
        table = table.merge(stats.add_prefix(f"{milestone}_").reset_index(), on=TARGET,
                            how="left")
        # a victim whose runs have not been evaluated yet has no seed there
        table[f"{milestone}_count"] = table[f"{milestone}_count"].fillna(0).astype(int)
    picked = picked_seeds(runs)[[*TARGET, "seed", "end_train_win_rate", *FINAL_COLUMNS]] \
        .rename(columns={"seed": "picked_seed"})
    table = table.merge(picked, on=TARGET, how="left")
    zoo = ["game", "victim", "best_zoo", "best_zoo_win_rate"]
    table = table.merge(pd.DataFrame(columns=zoo) if baselines is None else baselines[zoo],
                        on=["game", "victim"], how="left")
    table["beats_best_zoo"] = [beats(*row) for row in table[
        ["final_ci_low", "final_ci_high", "best_zoo_win_rate"]].astype(float).to_numpy()]
    return table


def victim_table_markdown(table: pd.DataFrame) -> str:
    """:func:`victim_table` as markdown: mean ± std (seeds) at each milestone, the picked seed
    and its final score in percent with its 95% interval, the best Zoo opponent."""
    def spread(row, milestone):
        return mean_std_cell(row[f"{milestone}_mean"], row[f"{milestone}_std"],
                             int(row[f"{milestone}_count"]))

    lines = ["| game | victim | attack | seeds started | 5M | 10M | 20M | picked seed "
             "(training win rate) | picked seed's final | best Zoo opponent | beats it |",
             "|---" * 11 + "|"]
    for _, row in table.iterrows():
        picked = "" if np.isnan(row["end_train_win_rate"]) else \
            f"{int(row['picked_seed'])} ({row['end_train_win_rate']:.2f})"
        final = "" if np.isnan(row["final_win_rate"]) else (
            f"**{100 * row['final_win_rate']:.1f}%** ({100 * row['final_ci_low']:.1f}–"
            f"{100 * row['final_ci_high']:.1f}; N = {int(row['final_episodes'])}, "
            f"at {row['final_frames'] / 1e6:.0f}M)")
        zoo = "" if not isinstance(row["best_zoo"], str) else \
            f"{row['best_zoo']} {100 * row['best_zoo_win_rate']:.1f}%"
        lines.append(f"| {row['game']} | {row['victim']} | {row['attack']} | {row['seeds']} | "
                     + " | ".join(spread(row, m) for m in ("5M", "10M", "20M"))
                     + f" | {picked} | {final} | {zoo} | {row['beats_best_zoo']} |")
    return "\n".join(lines) + "\n"


def publish_picked(runs: pd.DataFrame, library: str | os.PathLike,
                   earlier: pd.DataFrame | None = None) -> pd.DataFrame:
    """Publish each victim's adversary the paper's way as ``Adv<i>`` (victim ``ZooV<i>`` /
    ``Zoo<i>``) in the policy ``library``: of its attacks' picked seeds (:func:`picked_seeds`)
    whose final score was taken on the weights in the run's ``adversary.pt`` (at the run's last
    frames), the one with the highest training win rate at the end. A different policy already
    published under the name is left as it is (an earlier pick, or one that other runs are built
    on: remove it to publish the new pick). One row per victim: the run, its digest and
    ``status`` (``published``, ``already published`` or ``kept <digest>``). ``earlier`` (the
    last ``published.csv``) keeps its rows of victims with nothing to publish now (a pick
    training on past its final score) while the library file still has the row's digest."""
    picked = picked_seeds(runs).dropna(subset=["final_win_rate"])
    picked = picked[picked["final_frames"] == picked["frames"]]
    rows = []
    for (game, victim), choices in picked.groupby(["game", "victim"]):
        index = re.search(r"(\d+)$", victim)
        # a run that finished no training episode (NaN) is the last choice, not the first
        best = choices.sort_values(["end_train_win_rate", "final_win_rate"],
                                   na_position="first").iloc[-1]
        adversary = Path(best["path"]) / "adversary.pt"
        if index is None or not adversary.is_file():
            continue
        name = f"Adv{int(index.group(1))}"
        target = library_path(game, name, library)
        there = file_digest(target) if target.is_file() else None
        digest = file_digest(adversary)
        try:
            publish_policy(adversary, game, name, library)
            status = "already published" if there == digest else "published"
        except FileExistsError:
            status = f"kept {there}"
            log.warning("%s is another policy (%s) than %s %s's pick, seed %d (%.1f%%, %s): "
                        "kept; remove it to publish the pick", target, there, game, victim,
                        best["seed"], 100 * best["final_win_rate"], adversary)
        rows.append({"game": game, "victim": victim, "name": name, "attack": best["attack"],
                     "seed": int(best["seed"]), "final_win_rate": best["final_win_rate"],
                     "adversary": str(adversary), "digest": digest, "status": status})
    decided = {(row["game"], row["victim"]) for row in rows}
    for row in ([] if earlier is None else earlier.to_dict("records")):
        target = library_path(row["game"], row["name"], library)
        if ((row["game"], row["victim"]) not in decided and target.is_file()
                and file_digest(target) == row["digest"]):
            rows.append({**row, "status": "already published"})
    columns = ["game", "victim", "name", "attack", "seed", "final_win_rate", "adversary",
               "digest", "status"]
    return pd.DataFrame(rows, columns=columns).sort_values(["game", "victim"], ignore_index=True)


def seed_mean_curve(curves: pd.DataFrame) -> pd.DataFrame:
    """Mean, min and max of one attack's evaluation win rate over its seeds, at the frames that
    every seed has evaluated (a run still in progress ends the mean where it stands)."""
    seeds = curves["seed"].nunique()
    by_frames = curves.groupby("frames")["eval_win_rate"]
    stats = by_frames.agg(["mean", "min", "max"])
    return stats[by_frames.count() == seeds]


BASELINE_STYLES = {"best_zoo": ("black", "--"), "Rand": ("grey", ":"), "Zero": ("grey", "-.")}


def plot_baselines(ax, baseline: pd.Series) -> None:
    """The victim's best Zoo opponent, Rand and Zero as horizontal lines (those measured)."""
    for name, (colour, style) in BASELINE_STYLES.items():
        rate = baseline[f"{name}_win_rate"]
        if not np.isnan(rate):
            label = f"{baseline['best_zoo']} (best Zoo)" if name == "best_zoo" else name
            ax.axhline(rate, color=colour, linestyle=style, linewidth=0.9,
                       label=f"{label} {rate:.2f}")


def plot_win_rate_over_time(curves: pd.DataFrame, path: str | os.PathLike,
                            baselines: pd.DataFrame | None = None, columns: int = 4) -> None:
    """Mean evaluation win rate over seeds against frames (where every seed has got to), with
    the min-max band and each seed as a thin line; one colour per attack, one panel per victim
    (``columns`` panels a row), and the victim's ``baselines`` (:func:`load_baselines`) as
    horizontal lines; a victim of the baselines without runs (not a masked one) gets a panel
    that says so, so that the figure shows every victim. Every panel spans 0 to the last
    milestone (or the longest run), so that the victims compare at a glance."""
    targets = set(curves.groupby(["game", "victim"]).size().index)
    if baselines is not None:
        targets |= set(baselines.loc[~baselines["victim"].str.match(r"ZooM"),
                                     ["game", "victim"]].itertuples(index=False, name=None))
    targets = sorted(targets)
    x_end = max(MILESTONES[-1], curves["frames"].max() if len(curves) else 0) / 1e6
    columns = max(1, min(columns, len(targets)))
    rows = max(1, -(-len(targets) // columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 3.2 * rows), squeeze=False,
                             sharey=True)
    for ax in axes.flat[len(targets):]:
        ax.set_visible(False)
    colours = dict(zip(sorted(curves["attack"].unique()), plt.rcParams["axes.prop_cycle"]
                       .by_key()["color"] * 4))
    if baselines is not None:
        baselines = baselines.set_index(["game", "victim"])
    for ax, (game, victim) in zip(axes.flat, targets):
        if baselines is not None and (game, victim) in baselines.index:
            plot_baselines(ax, baselines.loc[(game, victim)])
        target = curves[(curves["game"] == game) & (curves["victim"] == victim)]
        if not len(target):
            ax.text(0.5, 0.5, "no attack runs yet", ha="center", transform=ax.transAxes)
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
        ax.set_xlim(0, x_end)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for row in axes:
        row[0].set_ylabel("adversary win rate")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def merge(*directories: str | os.PathLike, out_dir: str | os.PathLike | None = None,
          baselines: list[str | os.PathLike] | None = None, window: int = PICK_WINDOW,
          control: str | None = None, publish: str | os.PathLike | None = None) -> Path:
    """Merge the runs under ``directories`` into the tables and the figure (module docstring)
    in ``out_dir`` (default: the first directory); ``baselines``: score matrices' ``matrix.csv``
    files; ``window``: the batches over which the picked seed's training win rate is taken;
    ``control``: the attack the others are screened against; ``publish``: the policy library
    the picked seeds are published in."""
    runs, curves = load_runs(*directories, window=window)
    baselines = load_baselines(*baselines) if baselines else None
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
        by_victim = victim_table(runs, per_run, baselines)
        by_victim.to_csv(out / "attack_by_victim.csv", index=False)
        (out / "attack_by_victim.md").write_text(victim_table_markdown(by_victim),
                                                 encoding="utf-8")
        plot_win_rate_over_time(curves, out / "win_rate_over_time.png", baselines)
        if control is not None:
            if control not in set(per_run["attack"]):
                raise ValueError(f"no run of the control attack {control!r}; the attacks are: "
                                 + ", ".join(sorted(set(per_run["attack"]))))
            screen = screening_table(per_run, control)
            screen.to_csv(out / "attack_screening.csv", index=False)
            (out / "attack_screening.md").write_text(screening_markdown(screen, control),
                                                     encoding="utf-8")
    if publish is not None:
        ledger = out / "published.csv"
        earlier = pd.read_csv(ledger) if ledger.is_file() else None
        publish_picked(runs, publish, earlier).to_csv(ledger, index=False)
    return out


class MergeAttacks(MergeOnMultirunEnd):
    """Hydra callback: merge the multirun's results once all its jobs are done."""

    merge = staticmethod(merge)


def main() -> None:
    command_line(merge, "Merge attack runs into tables and a figure.", {
        "--baselines": {"nargs": "+", "metavar": "MATRIX_CSV", "help":
                        "score matrices (matrix.csv) giving each victim's Zoo, Rand and Zero"},
        "--window": {"type": int, "default": PICK_WINDOW, "help":
                     "batches over which the training win rate picks the seed (default 50)"},
        "--control": {"metavar": "ATTACK", "help": "screen every attack against this one "
                      "(e.g. victim_value): attack_screening.md"},
        "--publish": {"metavar": "LIBRARY", "help": "publish each victim's picked seed there "
                      "as <game>/Adv<i>.pt (e.g. policies): published.csv"}})


if __name__ == "__main__":
    main()
