# @package _global_
# Fine-tune the victim against an adversary (single mode), published as ZooSV1:
#   python run.py +experiment=defend_kad defence.adversary=Adv1
defaults:
  - defend
  - override /env: kad
