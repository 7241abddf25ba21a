# @package _global_
# The paper's experiment: every victim of every game, 5 seeds, one multirun:
#   python run.py -m +experiment=attack_kad +sweep=paper [hydra/launcher=local_pool|slurm]
# Each run resumes from its checkpoint when it is started again (preemption, relaunch).
# At the end, the runs are merged into attack_summary.csv and win_rate_over_time.png.
defaults:
  - override /hydra/callbacks: merge_attacks

resume: true
hydra:
  sweeper:
    params:
      +target: kad_ZooV1,kad_ZooV2,kad_ZooV3,ysnp_ZooV1,sumo_humans_Zoo1,sumo_humans_Zoo2,sumo_humans_Zoo3,sumo_ants_Zoo1,sumo_ants_Zoo2,sumo_ants_Zoo3,sumo_ants_Zoo4
      seed: 0,1,2,3,4
