# @package _global_
# Train an adversary against the paper's victim of this game: python run.py +experiment=attack_ysnp
defaults:
  - attack
  - override /env: ysnp
