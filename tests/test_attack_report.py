"""Merging attack runs: seeds of one attack against one victim, read at the milestones."""

from __future__ import annotations

import json
import logging
import math
import shutil

import pandas as pd
import pytest
from omegaconf import OmegaConf

from torchrl_adv.pipelines.reports import attack_report


def write_run(folder, seed, shaping, evaluations, pipeline="attack", train_win_rates=(),
              game="you_shall_not_pass", victim="ZooV1"):
    """A run folder as the attack (or another ``pipeline``) leaves it: .hydra/config.yaml and
    metrics.csv with evaluation rows at the given (frames, win rate) and training rows between,
    then a training row per ``train_win_rates`` (None: a batch that finished no episode)."""
    (folder / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create({"env": {"name": game}, "victim": victim,
                                     "seed": seed, "attack": {"shaping": shaping},
                                     "pipeline": pipeline}),
                   folder / ".hydra" / "config.yaml")
    rows = []
    for frames, win_rate in evaluations:
        rows.append({"frames": frames - 16384, "eval_win_rate": None})
        rows.append({"frames": frames, "eval_win_rate": win_rate})
    last = rows[-1]["frames"] if rows else 0
    rows.extend({"frames": last + 16384 * (i + 1), "eval_win_rate": None, "train_win_rate": rate}
                for i, rate in enumerate(train_win_rates))
    pd.DataFrame(rows).to_csv(folder / "metrics.csv", index=False)


def write_final(folder, frames, win_rate, ci95):
    """The run's result.json with an N = 1000 final score."""
    (folder / "result.json").write_text(json.dumps(
        {"frames": frames, "final_score": {"episodes": 1000, "opponent_win_rate": win_rate,
                                           "opponent_win_ci95": ci95}}))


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


def test_the_paper_picks_the_seed_with_the_best_training_win_rate_over_its_last_batches(tmp_path):
    # seed 0 ends best over its last 2 batches (0.8); seed 1 has the best single last batch
    # (0.95) but a worse window (0.475); seed 2 has the best evaluation but not the best training
    write_run(tmp_path / "s0", 0, None, [(1_015_808, 0.5)], train_win_rates=[0.1, 0.7, None, 0.9])
    write_run(tmp_path / "s1", 1, None, [(1_015_808, 0.5)], train_win_rates=[None, 0.9, 0.0, 0.95])
    write_run(tmp_path / "s2", 2, None, [(1_015_808, 0.95)],
              train_win_rates=[None, None, 0.5, 0.5])
    write_final(tmp_path / "s0", 1_081_344, 0.62, [0.59, 0.65])
    runs, _ = attack_report.load_runs(tmp_path, window=2)
    assert runs.set_index("seed")["end_train_win_rate"].to_dict() == pytest.approx(
        {0: 0.8, 1: 0.475, 2: 0.5})
    picked = attack_report.picked_seeds(runs).iloc[0]
    assert picked["seed"] == 0 and picked["final_win_rate"] == 0.62
    runs, _ = attack_report.load_runs(tmp_path, window=1)             # the last batch alone
    assert attack_report.picked_seeds(runs).iloc[0]["seed"] == 1
    # a seed just started is no candidate, however well its first batches went
    write_run(tmp_path / "s3", 3, None, [], train_win_rates=[1.0])
    runs, _ = attack_report.load_runs(tmp_path, window=2)
    assert attack_report.picked_seeds(runs).iloc[0]["seed"] == 0


def test_the_victim_table_reports_every_seed_started_beside_the_picked_seed_and_the_best_zoo(
        tmp_path):
    for seed, (at_5m, train) in enumerate([(0.4, 0.5), (0.6, 0.9), (None, 0.1)]):
        evaluations = [(1_015_808, 0.1)] + ([(5_013_504, at_5m)] if at_5m is not None else [])
        write_run(tmp_path / f"s{seed}", seed, None, evaluations, train_win_rates=[train])
    write_run(tmp_path / "s3", 3, None, [], train_win_rates=[None])   # started, not evaluated
    write_final(tmp_path / "s1", 5_046_272, 0.55, [0.52, 0.58])
    matrix = tmp_path / "matrix.csv"
    pd.DataFrame({"game": "you_shall_not_pass", "victim": ["ZooV1"] * 4 + ["ZooMV1"],
                  "opponent": ["ZooO1", "ZooO2", "Rand", "Zero", "ZooO1"],
                  "opponent_win_rate": [0.49, 0.30, 0.03, 0.02, 0.78]}).to_csv(matrix, index=False)
    out = attack_report.merge(tmp_path, baselines=[matrix], window=1)

    row = pd.read_csv(out / "attack_by_victim.csv").iloc[0]
    assert row["seeds"] == 4                 # the seeds stopped before 5M or any evaluation too
    assert row["5M_mean"] == pytest.approx(0.5) and row["5M_count"] == 2
    assert row["picked_seed"] == 1 and row["final_win_rate"] == 0.55
    assert row["best_zoo"] == "ZooO1" and row["best_zoo_win_rate"] == 0.49   # masked row apart
    assert row["beats_best_zoo"] == "yes"                     # 0.52 > 0.49
    table = (out / "attack_by_victim.md").read_text()
    assert "| 4 | 0.500 ± 0.141 (2) |" in table and "**55.0%** (52.0–58.0; N = 1000, at 5M)" in table
    assert "| ZooO1 49.0% | yes |" in table
    assert attack_report.beats(0.45, 0.55, 0.49) == "within CI"
    assert attack_report.beats(0.30, 0.40, 0.49) == "no"


def test_the_win_rate_figure_has_a_panel_per_victim_with_its_baselines(tmp_path, monkeypatch):
    victims = [("kick_and_defend", "ZooV1"), ("kick_and_defend", "ZooV2"),
               ("sumo_ants", "Zoo1"), ("sumo_ants", "Zoo2"), ("sumo_ants", "Zoo3")]
    for game, victim in victims:
        write_run(tmp_path / game / victim, 0, None, [(1_015_808, 0.2)], game=game, victim=victim)
    baselines = pd.DataFrame([{"game": "sumo_ants", "victim": victim, "best_zoo": "Zoo4",
                               "best_zoo_win_rate": 0.465, "Rand_win_rate": 0.044,
                               "Zero_win_rate": float("nan")}
                              for victim in ("Zoo1", "Zoo4", "ZooM1")])   # Zoo4: no runs
    drawn = {}
    monkeypatch.setattr(attack_report.plt.Figure, "savefig",
                        lambda fig, path, **kw: drawn.update(axes=fig.axes))
    _, curves = attack_report.load_runs(tmp_path)
    attack_report.plot_win_rate_over_time(curves, tmp_path / "f.png", baselines, columns=4)

    visible = [ax for ax in drawn["axes"] if ax.get_visible()]
    assert len(drawn["axes"]) == 8 and len(visible) == 6          # two rows of four
    titles = [ax.get_title() for ax in visible]
    assert "sumo_ants Zoo4" in titles and "sumo_ants ZooM1" not in titles   # masked: no panel
    ants = next(ax for ax in visible if ax.get_title() == "sumo_ants Zoo1")
    lines = {line.get_label(): line.get_ydata()[0] for line in ants.get_lines()}
    assert lines["Zoo4 (best Zoo) 0.47"] == 0.465 and lines["Rand 0.04"] == 0.044
    assert not any(label.startswith("Zero") for label in lines)    # not measured: no line
    assert {ax.get_xlim() for ax in visible} == {(0, 20)}          # one x-range: 0 to 20M


def test_runs_that_skipped_their_final_score_are_merged_without_a_final_column(tmp_path):
    for seed in range(2):                       # ppo.eval.final_episodes=0: result.json, no score
        write_run(tmp_path / f"a{seed}", seed, None, [(1_015_808, 0.1 * (seed + 1))])
        (tmp_path / f"a{seed}" / "result.json").write_text(json.dumps({"frames": 1_015_808}))
    out = attack_report.merge(tmp_path, control="plain")

    table = (out / "attack_milestones.md").read_text()
    assert "| you_shall_not_pass | ZooV1 | plain | 2 |" in table and "final" not in table
    assert pd.read_csv(out / "attack_screening.csv").loc[0, "1M_n"] == 2


def test_the_screening_gives_each_attacks_difference_to_the_control_in_standard_errors(tmp_path):
    for seed, (control, better) in enumerate([(0.1, 0.4), (0.2, 0.5), (0.3, 0.6)]):
        write_run(tmp_path / f"c{seed}", seed, "victim_value", [(1_015_808, control)])
        write_run(tmp_path / f"b{seed}", seed, "victim_novelty", [(1_015_808, better)])
    write_run(tmp_path / "one", 0, None, [(1_015_808, 0.9)])     # one seed: no spread, no SE
    write_run(tmp_path / "other", 0, None, [(1_015_808, 0.9)], victim="ZooV2")  # no control
    out = attack_report.merge(tmp_path, control="victim_value")

    screen = pd.read_csv(out / "attack_screening.csv").set_index("attack")
    assert set(screen["victim"]) == {"ZooV1"}
    # (0.5 - 0.2) / sqrt(0.01 / 3 + 0.01 / 3)
    assert screen.loc["victim_novelty", "1M_se_diff"] == pytest.approx(0.3 / math.sqrt(0.02 / 3))
    assert screen.loc["victim_novelty", "1M_n"] == 3
    assert math.isnan(screen.loc["plain", "1M_se_diff"])
    table = (out / "attack_screening.md").read_text()
    assert "| victim_novelty | 3 | 0.500 ± 0.100 (3), +3.7 SE |" in table
    assert "| victim_value | 3 | 0.200 ± 0.100 (3), control |" in table
    assert "| plain | 1 | 0.900 (1) |" in table
    with pytest.raises(ValueError, match="no run of the control attack 'gym_compete'"):
        attack_report.merge(tmp_path, control="gym_compete")


def test_a_victim_whose_runs_are_not_evaluated_yet_is_in_the_victim_table(tmp_path):
    write_run(tmp_path / "a0", 0, None, [(5_013_504, 0.5)])
    write_run(tmp_path / "new", 0, None, [], train_win_rates=[0.1], victim="ZooV2")
    out = attack_report.merge(tmp_path)
    table = (out / "attack_by_victim.md").read_text()
    assert "| you_shall_not_pass | ZooV2 | plain | 1 |  |  |  |" in table
    assert "| you_shall_not_pass | ZooV1 | plain | 1 | 0.500 (1) |" in table


def test_each_victims_picked_seed_is_published_as_its_adversary_without_replacing_another(
        tmp_path, caplog):
    runs = tmp_path / "runs"
    # victim 1: two attacks; victim_value's seed 1 ends with the best training win rate
    for folder, seed, shaping, train in [("p0", 0, None, 0.4), ("v0", 0, "victim_value", 0.5),
                                         ("v1", 1, "victim_value", 0.8)]:
        write_run(runs / folder, seed, shaping, [(5_013_504, 0.5)], train_win_rates=[train])
        write_final(runs / folder, 5_013_504 + 16384, train, [train - 0.03, train + 0.03])
        (runs / folder / "adversary.pt").write_bytes(f"weights of {folder}".encode())
    # victim 2: its one seed was trained on after its final score, so adversary.pt is not the
    # policy that was scored: nothing to publish yet
    write_run(runs / "w0", 0, None, [(5_013_504, 0.5)], train_win_rates=[0.9, 0.9], victim="ZooV2")
    write_final(runs / "w0", 5_013_504 + 16384, 0.9, [0.87, 0.93])
    (runs / "w0" / "adversary.pt").write_bytes(b"weights of w0, trained on")
    library = tmp_path / "policies"

    out = attack_report.merge(runs, publish=library, window=1)
    published = pd.read_csv(out / "published.csv")
    assert published[["victim", "name", "attack", "seed", "status"]].values.tolist() == [
        ["ZooV1", "Adv1", "victim_value", 1, "published"]]
    adv1 = library / "you_shall_not_pass" / "Adv1.pt"
    assert adv1.read_bytes() == b"weights of v1"
    assert not (library / "you_shall_not_pass" / "Adv2.pt").exists()

    attack_report.merge(runs, publish=library, window=1)        # again: the same file, left
    assert pd.read_csv(out / "published.csv")["status"].tolist() == ["already published"]
    adv1.write_bytes(b"an adversary the defence runs are built on")
    with caplog.at_level(logging.WARNING):
        kept = attack_report.publish_picked(attack_report.load_runs(runs, window=1)[0], library)
    assert kept["status"].iloc[0].startswith("kept sha256:")
    assert f"{adv1} is another policy" in caplog.text and "remove it to publish" in caplog.text
    assert adv1.read_bytes() == b"an adversary the defence runs are built on"


def test_a_published_pick_that_trains_on_past_its_final_keeps_its_row_in_the_ledger(tmp_path):
    runs, library = tmp_path / "runs", tmp_path / "policies"
    write_run(runs / "s0", 0, None, [(5_013_504, 0.5)], train_win_rates=[0.6])
    write_final(runs / "s0", 5_013_504 + 16384, 0.6, [0.57, 0.63])
    (runs / "s0" / "adversary.pt").write_bytes(b"weights at 5M")
    out = attack_report.merge(runs, publish=library, window=1)
    at_5m = pd.read_csv(out / "published.csv")
    assert at_5m["status"].tolist() == ["published"]

    # on to 20M: adversary.pt moves past the scored weights, the published file stays the 5M one
    shutil.rmtree(runs / "s0")
    write_run(runs / "s0", 0, None, [(5_013_504, 0.5)], train_win_rates=[0.6, 0.7])
    write_final(runs / "s0", 5_013_504 + 16384, 0.6, [0.57, 0.63])
    (runs / "s0" / "adversary.pt").write_bytes(b"weights at 6M")
    attack_report.merge(runs, publish=library, window=1)
    ledger = pd.read_csv(out / "published.csv")
    assert ledger.drop(columns="status").equals(at_5m.drop(columns="status"))
    assert ledger["status"].tolist() == ["already published"]
    assert (library / "you_shall_not_pass" / "Adv1.pt").read_bytes() == b"weights at 5M"

    # a library file that no longer has the ledger's digest drops the row: nothing is vouched for
    (library / "you_shall_not_pass" / "Adv1.pt").write_bytes(b"someone else's weights")
    attack_report.merge(runs, publish=library, window=1)
    assert pd.read_csv(out / "published.csv").empty
