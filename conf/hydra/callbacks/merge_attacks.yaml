# @package hydra.callbacks
# Merge the attack runs of a multirun: attack_summary.csv and win_rate_over_time.png.
merge_attacks:
  _target_: torchrl_adv.pipelines.reports.attack_report.MergeAttacks
