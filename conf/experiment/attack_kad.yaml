# @package _global_
# Train an adversary against the paper's victim of this game: python run.py +experiment=attack_kad
defaults:
  - attack
  - override /env: kad
