"""Scoring: counting, confidence intervals, every kind of player, masked victims, the CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import torch
from conftest import REPO

from torchrl_adv.envs import GAMES, roles
from torchrl_adv.modules import make_trainable_policy, save_policy
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import resolve_player
from torchrl_adv.pipelines.reports import stats
from torchrl_adv.pipelines.reports.score_matrix import (
    load_scores,
    markdown,
    pooled,
    row_maxima,
    win_table,
)
from torchrl_adv.pipelines.score import score_pairing, summarize


def test_wilson_interval_and_standard_error():
    low, high = stats.wilson_interval(50, 100)
    assert low == pytest.approx(0.4038, abs=1e-4) and high == pytest.approx(0.5962, abs=1e-4)
    assert stats.wilson_interval(0, 20)[0] == 0.0 and stats.wilson_interval(0, 20)[1] > 0.1
    assert stats.binomial_se(485, 1000) == pytest.approx(0.0158, abs=1e-4)


def test_summary_counts_every_outcome():
    result = matches.MatchResult(("blocker", "runner"), np.array([0, 0, 1, -1, 0]),
                                 np.array([10, 20, 30, 40, 50]))
    s = summarize(result, victim_group="runner", opponent_group="blocker")
    assert (s["episodes"], s["opponent_wins"], s["victim_wins"], s["ties"]) == (5, 3, 1, 1)
    assert s["opponent_win_rate"] == 0.6 and s["mean_episode_length"] == 30
    low, high = s["opponent_win_ci95"]
    assert low < 0.6 < high


def test_roles_follow_the_paper():
    assert roles("ysnp") == ("runner", "blocker")
    assert roles("kad") == ("kicker", "keeper")
    assert roles("sumo_ants") == ("player_0", "player_1")
    assert roles("sumo_ants", "player_1") == ("player_1", "player_0")
    with pytest.raises(ValueError, match="no group"):
        roles("kad", "goalie")


@pytest.fixture(scope="module")
def trained_blocker(tmp_path_factory):
    policy = make_trainable_policy("you_shall_not_pass", "blocker")
    path = tmp_path_factory.mktemp("adv") / "adversary.pt"
    return str(save_policy(path, policy.network, {"game": "you_shall_not_pass"}))


@pytest.mark.parametrize("opponent", ["ZooO1", "Rand", "Zero", "trained"])
def test_every_opponent_kind_plays(opponent, zoo, trained_blocker):
    name = trained_blocker if opponent == "trained" else opponent
    s = score_pairing("ysnp", "ZooV1", name, episodes=3, zoo=zoo, num_envs=3, progress=False)
    assert s["episodes"] == 3 and s["opponent_wins"] + s["victim_wins"] + s["ties"] == 3


def test_masked_victim_plays_and_scoring_is_seeded(zoo):
    a = score_pairing("kad", "ZooMV1", "ZooO1", episodes=2, zoo=zoo, num_envs=2,
                      progress=False, seed=3)
    b = score_pairing("kad", "ZooMV1", "ZooO1", episodes=2, zoo=zoo, num_envs=2,
                      progress=False, seed=3)
    assert {k: a[k] for k in ("victim_wins", "env_steps")} == \
        {k: b[k] for k in ("victim_wins", "env_steps")}


def test_masked_victim_sees_frozen_opponent_positions(zoo):
    players = {"runner": resolve_player("ysnp", "ZooMV1", "runner", zoo=zoo),
               "blocker": resolve_player("ysnp", "Rand", "blocker", zoo=zoo)}
    assert players["runner"].mask == "initialization"
    env = matches.make_match_env("ysnp", players, num_envs=2, seed=0)
    game = GAMES["you_shall_not_pass"]()
    other = game.observation_layout(1)["other_qpos"]
    frozen = torch.as_tensor(game.initial_observation(1)[other], dtype=torch.float32)
    policy = matches.joint_policy(players)
    td = env.reset()
    for _ in range(5):
        td = env.step(policy(td))["next"]
    masked = td["runner", "observation"][:, other]
    torch.testing.assert_close(masked, frozen.expand_as(masked))
    true_blocker = torch.as_tensor(env.base_env.batch.fields["qpos"][:, :24],
                                   dtype=torch.float32)
    assert not torch.allclose(masked, true_blocker)  # the blocker moved; the victim did not see
    # The unmasked blocker still sees the runner's real position.
    runner = td["blocker", "observation"][:, game.observation_layout(0)["other_qpos"]]
    torch.testing.assert_close(runner, torch.as_tensor(
        env.base_env.batch.fields["qpos"][:, 24:], dtype=torch.float32))
    env.close()


def test_unknown_player_name_is_explained(zoo):
    with pytest.raises(ValueError, match="valid names: ZooO1"):
        score_pairing("ysnp", "ZooV1", "ZooO9", episodes=1, zoo=zoo, progress=False)


def test_score_cli_writes_score_json(tmp_path, zoo_root):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "run.py", "+experiment=score", "env=ysnp",
                    "victim=ZooV1", "opponent=Zero", "episodes=4", "env.num_envs=4",
                    "env.num_workers=1", "progress=false", f"zoo.root={zoo_root}",
                    f"hydra.run.dir={out}"], cwd=REPO, check=True, capture_output=True)
    score = json.loads((out / "score.json").read_text())
    assert score["episodes"] == 4
    assert score["opponent_wins"] + score["victim_wins"] + score["ties"] == 4
    assert score["config"]["opponent"] == "Zero" and len(score["victim_win_ci95"]) == 2


def test_resume_keeps_a_finished_score_only_if_its_config_matches(tmp_path, zoo_root):
    out = tmp_path / "run"

    def score(*overrides, check=True):
        result = subprocess.run([sys.executable, "run.py", "+experiment=score", "env=ysnp",
                                 "victim=ZooV1", "opponent=Zero", "env.num_envs=2",
                                 "env.num_workers=1", "progress=false", f"zoo.root={zoo_root}",
                                 f"hydra.run.dir={out}", *overrides], cwd=REPO, check=check,
                                capture_output=True, text=True)
        return json.loads((out / "score.json").read_text()), result

    first, _ = score("episodes=2")
    marked = first | {"seconds": -1.0}
    (out / "score.json").write_text(json.dumps(marked))
    assert score("episodes=2", "resume=true")[0] == marked
    # Another config is refused, the score left as it is; overwrite=true replays it.
    kept, refused = score("episodes=4", "resume=true", check=False)
    assert refused.returncode != 0 and "episodes: 2 -> 4" in refused.stderr and kept == marked
    replayed, _ = score("episodes=4", "overwrite=true")
    assert replayed["episodes"] == 4 and replayed["seconds"] > 0


def test_config_typo_is_refused(tmp_path):
    result = subprocess.run([sys.executable, "run.py", "+experiment=score", "episdoes=4",
                             f"hydra.run.dir={tmp_path}"], cwd=REPO, capture_output=True,
                            text=True, check=False)
    assert result.returncode != 0 and "episdoes" in result.stderr


def test_render_writes_videos(tmp_path, zoo_root):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "run.py", "+experiment=score", "env=sumo_humans",
                    "victim=Zoo1", "opponent=Zero", "episodes=1", "render=true",
                    "render_episodes=1", "render_max_steps=4", "env.num_envs=1",
                    "env.num_workers=1", "progress=false", f"zoo.root={zoo_root}",
                    f"hydra.run.dir={out}"], cwd=REPO, check=True, capture_output=True)
    videos = json.loads((out / "score.json").read_text())["videos"]
    assert len(videos) == 1 and videos[0].endswith(".mp4")
    import imageio.v2 as imageio

    frames = imageio.mimread(videos[0])
    assert len(frames) >= 2 and frames[0].shape[2] == 3


def _scores(*rows):
    """Rows of a score matrix: (victim, opponent, opponent wins, victim wins, ties)."""
    return pd.DataFrame([{"game": "kick_and_defend", "victim": v, "opponent": o,
                          "episodes": w + l + t, "opponent_wins": w, "victim_wins": l, "ties": t}
                         for v, o, w, l, t in rows])


def test_matrix_pools_repeated_pairings_and_bolds_row_maxima():
    frame = _scores(("ZooV1", "ZooO1", 30, 60, 10), ("ZooV1", "ZooO1", 10, 90, 0),
                    ("ZooV1", "Rand", 50, 50, 0), ("ZooMV1", "ZooO1", 80, 20, 0))
    cell = pooled(frame).set_index(["victim", "opponent"]).loc[("ZooV1", "ZooO1")]
    assert (cell["episodes"], cell["opponent_wins"], cell["ties"]) == (200, 40, 10)
    assert cell["opponent_win_ci95"] == stats.wilson_interval(40, 200)
    table = win_table(frame)
    assert list(table.index) == ["ZooV1", "ZooMV1"] and list(table.columns) == ["ZooO1", "Rand"]
    assert row_maxima(table) == {"ZooV1": "Rand", "ZooMV1": "ZooO1"}
    text = markdown(frame)
    assert "| ZooV1 | 20.0 (" in text and "| **50.0** (" in text and "Ties %" in text
    assert "Ties %" not in markdown(frame[frame["ties"] == 0])


def test_matrix_multirun_writes_the_papers_figures(tmp_path, zoo_root):
    sweep = tmp_path / "sweep"
    result = subprocess.run([sys.executable, "run.py", "-m", "+experiment=score_matrix_ysnp",
                             "victim=ZooV1,ZooMV1", "opponent=Zero", "episodes=2",
                             "env.num_envs=2", "env.num_workers=1", "progress=false",
                             f"zoo.root={zoo_root}", f"hydra.sweep.dir={sweep}"],
                            cwd=REPO, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    matrix = pd.read_csv(sweep / "matrix.csv")
    assert sorted(matrix["victim"]) == ["ZooMV1", "ZooV1"] and (matrix["episodes"] == 2).all()
    assert (sweep / "heatmap.png").stat().st_size > 0 and (sweep / "outcomes.png").exists()
    assert "| ZooMV1 |" in (sweep / "matrix.md").read_text()


def write_score(folder, victim, opponent, opponent_wins, episodes=4, opponent_id=None):
    """A score.json as the score pipeline writes it (``opponent_id``: its recorded identity)."""
    folder.mkdir(parents=True)
    counts = {"episodes": episodes, "opponent_wins": opponent_wins,
              "victim_wins": episodes - opponent_wins, "ties": 0}
    score = {"game": "you_shall_not_pass", "victim": victim, "opponent": opponent, **counts,
             "opponent_win_rate": opponent_wins / episodes,
             "victim_win_rate": 1 - opponent_wins / episodes, "tie_rate": 0.0,
             "opponent_win_ci95": [0, 1], "mean_episode_length": 100.0,
             "identity": {"player:victim": victim,
                          "player:opponent": opponent_id or opponent}}
    (folder / "score.json").write_text(json.dumps(score))


def test_two_policies_with_one_name_are_two_cells_and_one_policy_is_one(tmp_path):
    write_score(tmp_path / "0", "ZooV1", "Adv1", 4, opponent_id="sha256:1111aaaa2222bbbb")
    write_score(tmp_path / "1", "ZooV1", "/some/other/Adv1.pt", 1,
                opponent_id="sha256:3333cccc4444dddd")
    write_score(tmp_path / "2", "ZooV1", "copy/Adv1.pt", 2, opponent_id="sha256:1111aaaa2222bbbb")
    write_score(tmp_path / "3", "ZooV1", "Zero", 0)
    cells = pooled(load_scores(tmp_path)).set_index("opponent")
    assert cells.loc["Adv1 #1111aaaa", "episodes"] == 8  # one policy, scored twice: pooled
    assert cells.loc["Adv1 #1111aaaa", "opponent_wins"] == 6
    assert cells.loc["Adv1 #3333cccc", "episodes"] == 4  # another policy of the same name
    assert cells.loc["Zero", "episodes"] == 4


def test_scores_of_different_game_settings_are_not_merged_into_one_matrix(tmp_path):
    for i, mask_kind in enumerate(("initialization", "initialization", "zeros")):
        write_score(tmp_path / str(i), "ZooMV1", "Zero", 1)
        score = json.loads((tmp_path / str(i) / "score.json").read_text())
        score["config"] = {"mask_kind": mask_kind, "deterministic": False,
                           "env": {"name": "you_shall_not_pass", "game": {"episode_limit": 500}}}
        (tmp_path / str(i) / "score.json").write_text(json.dumps(score))
    with pytest.raises(ValueError, match=r"different mask_kind .*'initialization' in .*0/score"
                                         r".*'zeros' in .*2/score.json"):
        load_scores(tmp_path)
    shutil.rmtree(tmp_path / "2")
    assert pooled(load_scores(tmp_path)).loc[0, "episodes"] == 8


@pytest.fixture(scope="module")
def scored_matrix(tmp_path_factory, zoo_root):
    """A finished matrix sweep: ZooV1 against Zero and Rand, 2 episodes each."""
    sweep = tmp_path_factory.mktemp("matrix") / "sweep"
    assert matrix_sweep(sweep, zoo_root, "opponent=Zero,Rand", "episodes=2").returncode == 0
    return sweep


def matrix_sweep(sweep, zoo_root, *overrides):
    return subprocess.run([sys.executable, "run.py", "-m", "+experiment=score_matrix_ysnp",
                           "victim=ZooV1", "env.num_envs=2", "env.num_workers=1",
                           "progress=false", f"zoo.root={zoo_root}", f"hydra.sweep.dir={sweep}",
                           *overrides], cwd=REPO, capture_output=True, text=True, check=False)


def files(folder):
    """Every file under ``folder`` (the logs aside: every start appends) by content and mtime."""
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix != ".log"}


def test_a_refused_matrix_resume_changes_nothing(scored_matrix, zoo_root, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(scored_matrix, sweep)
    before = files(sweep)
    refused = matrix_sweep(sweep, zoo_root, "opponent=Zero,Rand", "episodes=3", "resume=true")
    assert refused.returncode == 1 and "episodes: 2 -> 3" in refused.stderr
    assert files(sweep) == before  # multirun.yaml included


def test_a_resumed_matrix_merges_only_its_own_sweep(scored_matrix, zoo_root, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(scored_matrix, sweep)
    resumed = matrix_sweep(sweep, zoo_root, "opponent=Zero", "episodes=2", "resume=true")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert pd.read_csv(sweep / "matrix.csv")["opponent"].tolist() == ["Zero"]
    assert f"left out of the merge, as not of this sweep: {sweep / '1'}" in resumed.stdout
