# @package _global_
# Every victim against every opponent of the game, merged into the paper's figures:
#   python run.py -m +experiment=score_matrix_ysnp [episodes=1000]
# Add trained adversaries with e.g. opponent=ZooO1,Rand,Zero,path/to/adversary.pt
defaults:
  - score
  - override /env: ysnp
  - override /hydra/callbacks: merge_scores

hydra:
  sweeper:
    params:
      victim: ZooV1,ZooMV1
      opponent: ZooO1,Rand,Zero
