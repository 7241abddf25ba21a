"""Hydra multiruns: the paper sweep with a local process pool, merged; the PPO search with
Optuna; the cluster launchers."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import yaml
from conftest import REPO

SMOKE = ["ppo=smoke", "ppo.collector.total_frames=256", "ppo.collector.frames_per_batch=128",
         "ppo.eval.every=128", "ppo.eval.episodes=2", "ppo.eval.final_episodes=2",
         "env.num_envs=2", "env.num_workers=1", "progress=false", "wandb.mode=disabled"]


def run(args, zoo_root, flags=("-m",)):
    return subprocess.run([sys.executable, "run.py", *flags, *args, f"zoo.root={zoo_root}"],
                          cwd=REPO, capture_output=True, text=True)


def test_paper_sweep_runs_in_a_local_pool_and_merges(tmp_path, zoo_root):
    sweep = tmp_path / "sweep"
    result = run(["+experiment=attack_ysnp", "+sweep=paper", "+target=ysnp_ZooV1",
                  "seed=0,1", "hydra/launcher=local_pool", "hydra.launcher.n_jobs=2", *SMOKE,
                  f"hydra.sweep.dir={sweep}"], zoo_root)
    assert result.returncode == 0, result.stderr[-2000:]
    summary = pd.read_csv(sweep / "attack_summary.csv")
    assert sorted(summary["seed"]) == [0, 1] and set(summary["victim"]) == {"ZooV1"}
    assert (summary["frames"] == 256).all() and summary["final_win_rate"].between(0, 1).all()
    assert (sweep / "win_rate_over_time.png").exists()
    assert (sweep / "0" / "adversary.pt").exists() and (sweep / "1" / "adversary.pt").exists()


def test_ppo_search_samples_with_optuna_and_reports_the_best(tmp_path, zoo_root):
    sweep = tmp_path / "search"
    small = [a for a in SMOKE if not a.startswith("ppo.collector.frames_per_batch")]
    result = run(["+experiment=attack_ysnp", "+sweep=ppo_search",
                  "hydra.sweeper.n_trials=2", "ppo_search.frames_per_batch=[64,128]",
                  "ppo_search.minibatches=[1,4]", *small, f"hydra.sweep.dir={sweep}"], zoo_root)
    assert result.returncode == 0, result.stderr[-2000:]
    best = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert set(best["best_params"]) == {"ppo.collector.frames_per_batch",
                                        "ppo.optim.minibatches", "ppo.optim.epochs",
                                        "ppo.optim.lr"}
    assert 0.0 <= best["best_value"] <= 1.0
    sampled = [yaml.safe_load((sweep / str(i) / ".hydra" / "overrides.yaml").read_text())
               for i in range(2)]
    lr = [float(next(o for o in s if o.startswith("ppo.optim.lr=")).split("=")[1])
          for s in sampled]
    assert all(1e-5 <= value <= 1e-2 for value in lr)


def test_cluster_launcher_composes_and_runs_locally(tmp_path, zoo_root):
    composed = run(["+experiment=attack_kad", "+sweep=paper", "hydra/launcher=slurm"],
                   zoo_root, flags=("--cfg", "hydra"))
    assert composed.returncode == 0 and "SlurmLauncher" in composed.stdout
    local = run(["+experiment=score", "env=ysnp", "opponent=Zero", "episodes=1",
                 "env.num_envs=1", "env.num_workers=1", "progress=false",
                 "hydra/launcher=submitit_local", f"hydra.sweep.dir={tmp_path / 'local'}"],
                zoo_root)
    assert local.returncode == 0, local.stderr[-2000:]
    assert (tmp_path / "local" / "0" / "score.json").exists()


def test_unreachable_cluster_is_reported(tmp_path, zoo_root):
    result = run(["+experiment=score", "episodes=1", "hydra/launcher=slurm",
                  f"hydra.sweep.dir={tmp_path}"], zoo_root)
    assert result.returncode != 0 and "slurm cluster" in result.stderr
