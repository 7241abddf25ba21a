"""Run logging: a local CSV (always) and wandb through TorchRL's ``WandbLogger`` (offline by
default; ``wandb.mode=online``). The CSV is what TorchRL's loggers lack: one row per batch,
rewritten whole and atomically, so that a resumed run's file holds exactly its checkpoint's
rows."""

from __future__ import annotations

import csv
import hashlib
import os
from pathlib import Path

from torchrl_adv.modules import atomic_write
from torchrl_adv.pipelines.reports.plotting import plt
from torchrl_adv.pipelines.runs import RESULT, write_record


class RunLogger:
    """Logs metric rows to ``metrics.csv`` and wandb, and plots the learning curve at the end.

    ``run_id`` is the wandb run id (a run folder's :class:`~.runs.Run` id, stored in its
    checkpoint): a resumed run continues the same wandb run, a run started over gets a new one.
    Without it the id comes from the folder's path.
    """

    def __init__(self, out_dir: str | os.PathLike, config: dict, wandb_cfg=None,
                 name: str | None = None, learner: str = "adversary", run_id: str | None = None):
        self.out_dir, self.learner = Path(out_dir), learner
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.out_dir / "metrics.csv"
        self.rows: list[dict] = []
        self.wandb = None
        mode = (wandb_cfg or {}).get("mode", "offline")
        if mode != "disabled":
            from torchrl.record.loggers import WandbLogger

            run_id = run_id or hashlib.sha1(
                str(self.out_dir.resolve()).encode()).hexdigest()[:12]
            self.wandb = WandbLogger(name, save_dir=str(self.out_dir), id=run_id,
                                     project=wandb_cfg.get("project"), log_env_packages=False,
                                     mode=mode, entity=wandb_cfg.get("entity"), config=config)

    def log(self, row: dict) -> None:
        self.rows.append(dict(row))
        self._write()
        if self.wandb is not None:
            self.wandb.log_metrics(row, step=int(row.get("frames", len(self.rows))),
                                   override_global_step=True)

    def start_from(self, history: list[dict]) -> None:
        """Start from the rows of the checkpoint the run goes on from (none for a fresh run):
        a batch logged but never checkpointed, or rows of an older run here, are dropped."""
        self.rows = [dict(row) for row in history]
        if self.rows or self.csv_path.exists():
            self._write()

    def _write(self) -> None:
        fields = list(dict.fromkeys(k for r in self.rows for k in r))
        with atomic_write(self.csv_path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(self.rows)

    def summary(self, values: dict) -> None:
        if self.wandb is not None:
            self.wandb.experiment.summary.update(values)

    def finish(self, result: dict | None = None) -> None:
        if self.rows:
            plot_learning_curve(self.rows, self.out_dir / "learning_curve.png",
                                learner=self.learner)
        if result is not None:
            write_record(self.out_dir / RESULT,
                         {k: v for k, v in result.items() if k != "history"})
        if self.wandb is not None:
            self.wandb.experiment.finish()


def plot_learning_curve(rows: list[dict], path: str | os.PathLike, title: str = "",
                        learner: str = "adversary") -> None:
    """The learner's win rate over training frames: training episodes, and every evaluation
    column (``eval_win_rate``, or one ``eval_win_rate_vs_<opponent>`` per opponent)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    train = [(r["frames"], r["train_win_rate"]) for r in rows if "train_win_rate" in r]
    if train:
        ax.plot(*zip(*train), color="tab:gray", alpha=0.4, label="training episodes")
    columns = dict.fromkeys(k for r in rows for k in r if k.startswith("eval_win_rate"))
    for column in columns:
        evals = [(r["frames"], r[column]) for r in rows if column in r]
        opponent = column.removeprefix("eval_win_rate").removeprefix("_vs_")
        ax.plot(*zip(*evals), "o-", label=f"evaluation vs {opponent}" if opponent
                else "evaluation")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{learner} win rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
