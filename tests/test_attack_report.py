"""Merging attack runs: seeds of one attack against one victim, read at the milestones."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest
from omegaconf import OmegaConf

from torchrl_adv.pipelines import attack_report


def write_run(folder, seed, shaping, evaluations, pipeline="attack"):
    """A run folder as the attack (or another ``pipeline``) leaves it: .hydra/config.yaml and
    metrics.csv with evaluation rows at the given (frames, win rate) and training rows between."""
    (folder / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create({"env": {"name": "you_shall_not_pass"}, "victim": "ZooV1",
                                     "seed": seed, "attack": {"shaping": shaping},
                                     "pipeline": pipeline}),
                   folder / ".hydra" / "config.yaml")
    rows = []
    for frames, win_rate in evaluations:
        rows.append({"frames": frames - 16384, "eval_win_rate": None})
        rows.append({"frames": frames, "eval_win_rate": win_rate})
    pd.DataFrame(rows).to_csv(folder / "metrics.csv", index=False)


def test_seeds_of_each_attack_are_merged_at_the_milestones(tmp_path):
    write_run(tmp_path / "a0", 0, None, [(1_015_808, 0.1), (2_015_232, 0.2), (5_013_504, 0.5)])
    write_run(tmp_path / "a1", 1, None, [(1_015_808, 0.3), (2_015_232, 0.4)])
    write_run(tmp_path / "b0", 0, "victim_value", [(1_015_808, 0.6), (2_015_232, 0.8)])
    write_run(tmp_path / "b1", 1, ["victim_value", "dense_anneal"], [(1_015_808, 0.9)])
    out = attack_report.merge(tmp_path)

    per_run = pd.read_csv(out / "attack_milestones.csv").set_index(["attack", "seed"])
    assert per_run.loc[("plain", 0), ["1M", "2M", "5M"]].tolist() == [0.1, 0.2, 0.5]
    assert math.isnan(per_run.loc[("plain", 1), "5M"])       # stopped before 5M
    assert per_run.loc[("victim_value", 0), "2M"] == 0.8
    assert per_run.loc[("victim_value+dense_anneal", 1), "1M"] == 0.9

    table = (out / "attack_milestones.md").read_text()
    plain = next(line for line in table.splitlines() if "| plain |" in line)
    assert "**0.200** ± 0.141 (0.100 0.300)" in plain and "**0.500** (0.500)" in plain
    assert "10M" not in table                                  # no seed reached it
    summary = pd.read_csv(out / "attack_summary_by_victim.csv").set_index("attack")
    assert summary.loc["plain", "count"] == 2 and summary.loc["plain", "mean"] == pytest.approx(0.45)
    assert (out / "win_rate_over_time.png").stat().st_size > 0


def test_final_scores_get_their_own_column_and_the_mean_curve_stops_at_the_shortest_seed(tmp_path):
    write_run(tmp_path / "b0", 0, "victim_value", [(1_015_808, 0.2), (2_015_232, 0.4)])
    write_run(tmp_path / "b1", 1, "victim_value", [(1_015_808, 0.4)])
    (tmp_path / "b0" / "result.json").write_text(json.dumps(
        {"final_score": {"episodes": 1000, "opponent_win_rate": 0.739}}))
    out = attack_report.merge(tmp_path)

    header, _, row = (out / "attack_milestones.md").read_text().splitlines()
    assert header.endswith("| final (N = 1000) |")
    assert row.endswith("| **0.739** (0.739) |")
    _, curves = attack_report.load_runs(tmp_path)
    mean = attack_report.seed_mean_curve(curves)
    assert mean.index.tolist() == [1_015_808]                 # seed 1 has not reached 2M
    assert mean.loc[1_015_808].tolist() == pytest.approx([0.3, 0.2, 0.4])


def test_final_scores_taken_at_different_frames_are_never_averaged_together(tmp_path):
    finals = ((0, 20_004_864, 0.76), (1, 19_988_480, 0.70), (2, 5_013_504, 0.26))
    for seed, frames, win_rate in finals:
        write_run(tmp_path / f"b{seed}", seed, "dense_anneal", [(1_015_808, 0.2)])
        (tmp_path / f"b{seed}" / "result.json").write_text(json.dumps(
            {"frames": frames, "final_score": {"episodes": 1000, "opponent_win_rate": win_rate}}))
    out = attack_report.merge(tmp_path)

    header, _, row = (out / "attack_milestones.md").read_text().splitlines()
    assert header.endswith("| final (N = 1000, at 5M) | final (N = 1000, at 20M) |")
    assert row.endswith("| **0.260** (0.260) | **0.730** ± 0.042 (0.760 0.700) |")
    summary = pd.read_csv(out / "attack_summary_by_victim.csv").set_index("final_frames_millions")
    assert summary.loc[20, "count"] == 2 and summary.loc[20, "mean"] == pytest.approx(0.73)
    assert summary.loc[5, "count"] == 1 and summary.loc[5, "mean"] == pytest.approx(0.26)


def test_a_run_trained_on_after_its_final_score_reports_both_scores(tmp_path):
    write_run(tmp_path / "b0", 0, "dense_anneal", [(1_015_808, 0.2), (5_013_504, 0.2)])
    (tmp_path / "b0" / "result.json").write_text(json.dumps(
        {"frames": 20_004_864, "final_score": {"episodes": 1000, "opponent_win_rate": 0.759},
         "earlier_final_scores": [{"frames": 5_013_504, "final_score": {
             "episodes": 1000, "opponent_win_rate": 0.219}}]}))
    out = attack_report.merge(tmp_path)

    header, _, row = (out / "attack_milestones.md").read_text().splitlines()
    assert header.endswith("| 5M | final (N = 1000, at 5M) | final (N = 1000, at 20M) |")
    assert row.endswith("| **0.219** (0.219) | **0.759** (0.759) |")
    runs = pd.read_csv(out / "attack_summary.csv")
    assert runs["final_frames"].tolist() == [5_013_504, 20_004_864]


def test_a_run_found_twice_counts_once_and_two_runs_of_one_seed_are_refused(tmp_path):
    write_run(tmp_path / "sweep" / "b0", 0, "dense_anneal", [(1_015_808, 0.2)])
    write_run(tmp_path / "defence", 0, "dense_anneal", [(1_015_808, 0.9)], pipeline="defend")
    runs, curves = attack_report.load_runs(tmp_path, tmp_path / "sweep")
    assert len(runs) == 1 and len(curves) == 1

    write_run(tmp_path / "rerun" / "b0", 0, "dense_anneal", [(1_015_808, 0.4)])
    with pytest.raises(ValueError, match=r"seed 0: .*rerun/b0 and .*sweep/b0"):
        attack_report.load_runs(tmp_path)


def test_a_sweep_whose_runs_cannot_be_merged_ends_with_the_reason_logged(tmp_path, caplog):
    for folder in ("a", "b"):
        write_run(tmp_path / folder, 0, None, [(1_015_808, 0.2)])
    sweep = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}})
    attack_report.MergeAttacks().on_multirun_end(sweep)
    assert "were not merged: two runs of you_shall_not_pass vs ZooV1" in caplog.text
    assert not (tmp_path / "attack_summary.csv").exists()
