# @package _global_
# Train an adversary against the paper's victim of a game (the game is an override):
#   python run.py +experiment=attack env=kad          (attack_kad, attack_ysnp, ... pick the game)
# The learner pipeline (torchrl_adv/pipelines/training/learner.py) with the adversary as the learner.
# Its settings: victim (the env's), the ppo and attack groups, init_from (a saved policy to start
# from instead of a fresh MLP), save_as (e.g. Adv1: also publish the adversary as
# <zoo.library>/<game>/Adv1.pt; save_as_overwrite: true lets it replace one published there, never
# a smoke run's), resume_dir (with resume=true: the folder of the run to continue, if not
# hydra.run.dir). Defaults, types and ranges: AttackRunSettings in torchrl_adv/pipelines/settings.py.
defaults:
  - /ppo: default
  - /attack: default
  - override /settings@_here_: attack
  - _self_

pipeline: attack
