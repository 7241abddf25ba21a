"""Run files hold no absolute path of the machine that made them (issue 40): paths are spelled
relative to the project, and a run folder copied into another project resumes and scores."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO
from omegaconf import OmegaConf

from torchrl_adv.modules import make_trainable_policy, save_policy
from torchrl_adv.pipelines import runs
from torchrl_adv.pipelines.playing.players import file_digest, resolve_player

ATTACK = ["+experiment=attack_ysnp", "ppo=smoke", "ppo.collector.frames_per_batch=128",
          "ppo.eval.every=256", "ppo.eval.episodes=2", "ppo.eval.final_episodes=2",
          "env.num_envs=2", "env.num_workers=1", "progress=false", "wandb.mode=disabled"]


def run_in(project: Path, *overrides: str) -> None:
    """``python run.py OVERRIDES`` started in ``project``, as its own checkout would be."""
    done = subprocess.run([sys.executable, str(REPO / "run.py"), *overrides], cwd=project,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]


def texts(folder: Path) -> dict[str, str]:
    """Every text file under ``folder`` (run records, configs, logs, metrics)."""
    return {str(path.relative_to(folder)): path.read_text()
            for path in folder.rglob("*") if path.suffix in (".json", ".yaml", ".log", ".csv")}


def test_portable_spells_paths_of_the_project_and_its_neighbours_relative(tmp_path):
    root = tmp_path / "project"
    text = (f"hydra.run.dir={root}/results/attack.shaping=null,seed=0 cwd: {root} "
            f"zoo.root={tmp_path}/shared/agent-zoo {root}x/y file://{root}/conf")
    assert runs.portable(text, root) == (
        "hydra.run.dir=results/attack.shaping=null,seed=0 cwd: . zoo.root=../shared/agent-zoo "
        f"../projectx/y file://{root}/conf")
    assert runs.portable(text, root, above=False).startswith(
        f"hydra.run.dir=results/attack.shaping=null,seed=0 cwd: . zoo.root={tmp_path}/")
    assert runs.portable("/elsewhere/run", root) == "/elsewhere/run"  # not on the project's side


def test_a_run_folder_copied_into_another_project_resumes_and_scores(tmp_path, zoo_root):
    shared, made, moved = tmp_path / "shared", tmp_path / "made", tmp_path / "moved"
    shared.mkdir()
    made.mkdir()
    (shared / "agent-zoo").symlink_to(zoo_root)
    run_in(made, *ATTACK, "ppo.collector.total_frames=256", f"zoo.root={shared / 'agent-zoo'}",
           f"zoo.library={made / 'library'}", f"hydra.run.dir={made / 'results' / 'run'}")
    folder = made / "results" / "run"
    written = texts(folder)
    assert {"result.json", "run.log", ".hydra/config.yaml", ".hydra/hydra.yaml",
            ".hydra/overrides.yaml"} <= set(written)
    assert [name for name, text in written.items() if str(tmp_path) in text] == []
    assert json.loads(written["result.json"])["adversary"] == "results/run/adversary.pt"
    config = OmegaConf.load(folder / ".hydra" / "config.yaml")
    assert (config.zoo.root, config.zoo.library) == ("../shared/agent-zoo", "library")
    assert "- hydra.run.dir=results/run\n" in written[".hydra/hydra.yaml"]

    moved.mkdir()
    shutil.copytree(made / "results", moved / "results")
    shutil.rmtree(made)  # the project that made it is gone
    run_in(moved, *ATTACK, "ppo.collector.total_frames=384", "zoo.root=../shared/agent-zoo",
           "hydra.run.dir=results/run", "resume=true")
    folder = moved / "results" / "run"
    with (folder / "metrics.csv").open() as f:
        assert [int(float(row["frames"])) for row in csv.DictReader(f)] == [128, 256, 384]
    result = json.loads((folder / "result.json").read_text())
    assert result["frames"] == 384 and [s["frames"] for s in result["earlier_final_scores"]] \
        == [256]

    run_in(moved, "-m", "+experiment=score", "env=ysnp", "victim=ZooV1",
           "opponent=results/run/adversary.pt", "episodes=2", "env.num_envs=2",
           "env.num_workers=1", "progress=false", f"zoo.root={shared / 'agent-zoo'}",
           f"hydra.sweep.dir={moved / 'results' / 'scores'}")
    score = json.loads((moved / "results" / "scores" / "0" / "score.json").read_text())
    assert score["opponent"] == "results/run/adversary.pt" and score["episodes"] == 2
    assert score["identity"]["player:opponent"] == file_digest(folder / "adversary.pt")
    assert [name for name, text in texts(moved / "results").items() if str(tmp_path) in text] \
        == []


def test_a_run_folder_plays_its_trained_policy_and_a_policy_is_the_same_player_by_any_path(
        tmp_path):
    policy = make_trainable_policy("you_shall_not_pass", "blocker")
    file = save_policy(tmp_path / "run" / "adversary.pt", policy.network, {"group": "blocker"})
    player = resolve_player("ysnp", str(tmp_path / "run"), "blocker")
    assert (player.name, player.file) == (str(tmp_path / "run"), str(file))
    assert player.policy.network is not None
    (tmp_path / "run" / "victim.pt").write_bytes(file.read_bytes())
    with pytest.raises(FileNotFoundError, match="holds none, or both, of adversary.pt"):
        resolve_player("ysnp", str(tmp_path / "run"), "blocker")
    stored = {"opponent": "/old/place/adversary.pt", "player:opponent": file_digest(file),
              "seed": 0}
    moved = {**stored, "opponent": "results/run/adversary.pt"}
    assert runs.identity_differences(stored, moved) == []
    assert runs.identity_differences(stored, {**moved, "player:opponent": "Rand"}) == [
        f"player:opponent: '{file_digest(file)}' -> 'Rand'"]
