# @package _global_
# Train an adversary against the paper's victim of this game: python run.py +experiment=attack_sumo_humans
defaults:
  - attack
  - override /env: sumo_humans
