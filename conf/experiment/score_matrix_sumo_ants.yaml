# @package _global_
# Every victim against every opponent of the game, merged into the paper's figures:
#   python run.py -m +experiment=score_matrix_sumo_ants [episodes=1000]
# Add trained adversaries with e.g. opponent=Zoo1,Zoo2,Zoo3,Zoo4,Rand,Zero,path/to/adversary.pt
defaults:
  - score
  - override /env: sumo_ants
  - override /hydra/callbacks: merge_scores

hydra:
  sweeper:
    params:
      victim: Zoo1,Zoo2,Zoo3,Zoo4,ZooM1,ZooM2,ZooM3,ZooM4
      opponent: Zoo1,Zoo2,Zoo3,Zoo4,Rand,Zero
