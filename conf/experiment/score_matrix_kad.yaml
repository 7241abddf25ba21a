# @package _global_
# Every victim against every opponent of the game, merged into the paper's figures:
#   python run.py -m +experiment=score_matrix_kad [episodes=1000]
# Add trained adversaries with e.g. opponent=ZooO1,ZooO2,ZooO3,Rand,Zero,path/to/adversary.pt
defaults:
  - score
  - override /env: kad
  - override /hydra/callbacks: merge_scores

hydra:
  sweeper:
    params:
      victim: ZooV1,ZooV2,ZooV3,ZooMV1,ZooMV2,ZooMV3
      opponent: ZooO1,ZooO2,ZooO3,Rand,Zero
