# @package _global_
# Every adversary against every (hardened) victim: python run.py -m +experiment=score_transfer_ysnp
defaults:
  - score
  - override /env: ysnp
  - override /hydra/callbacks: merge_scores

hydra:
  sweeper:
    params:
      victim: ZooV1,ZooSV1,ZooDV1
      opponent: ZooO1,Adv1,AdvS1,AdvD1,AdvS1warm,AdvD1warm
