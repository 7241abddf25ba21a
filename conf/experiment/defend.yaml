# @package _global_
# Fine-tune the victim of a game against an adversary, published as ZooSV1 (the game is an
# override; defend_ysnp, defend_kad, defend_dual_* pick the game and the mode):
#   python run.py +experiment=defend env=ysnp defence.adversary=Adv1
# The learner pipeline (torchrl_adv/pipelines/training/learner.py) with the victim as the learner.
# Its settings: victim (the env's), the ppo group (the same PPO as the attack), defence.mode
# (single: the adversary only; dual: a coin per episode picks the adversary, with
# defence.adversary_probability 0.5, or defence.zoo_opponent), defence.adversary (Adv1: a library
# name or a path), defence.reward (sparse: +1 win / -1 loss or tie; game: the game's goal and
# dense reward), defence.save_as (ZooSV1: published as <zoo.library>/<game>/ZooSV1.pt; null: not
# published; save_as_overwrite: true lets it replace one published there, never a smoke run's),
# resume_dir. Defaults, types and ranges: DefendRunSettings in torchrl_adv/pipelines/settings.py.
defaults:
  - /ppo: default
  - override /settings@_here_: defend
  - _self_

pipeline: defend
