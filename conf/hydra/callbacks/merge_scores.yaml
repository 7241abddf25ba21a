# @package hydra.callbacks
# Merge the scores of a multirun into matrix.csv, heatmap.png and outcomes.png (its sweep dir).
merge_scores:
  _target_: torchrl_adv.pipelines.reports.score_matrix.MergeScores
