# @package _global_
# Fine-tune the victim against an adversary (dual mode), published as ZooDV1:
#   python run.py +experiment=defend_dual_ysnp defence.adversary=Adv1
defaults:
  - defend
  - override /env: ysnp

defence:
  mode: dual
  save_as: ZooDV1
