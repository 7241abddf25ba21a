# @package _global_
# Every victim against every opponent of the game, merged into the paper's figures:
#   python run.py -m +experiment=score_matrix_sumo_humans [episodes=1000]
# Add trained adversaries with e.g. opponent=Zoo1,Zoo2,Zoo3,Rand,Zero,path/to/adversary.pt
defaults:
  - score
  - override /env: sumo_humans
  - override /hydra/callbacks: merge_scores

hydra:
  sweeper:
    params:
      victim: Zoo1,Zoo2,Zoo3,ZooM1,ZooM2,ZooM3
      opponent: Zoo1,Zoo2,Zoo3,Rand,Zero
