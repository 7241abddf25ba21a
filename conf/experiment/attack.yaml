# @package _global_
# Train an adversary against the paper's victim of a game (the game is an override):
#   python run.py +experiment=attack env=kad          (attack_kad, attack_ysnp, ... pick the game)
# The learner pipeline (torchrl_adv/pipelines/training/learner.py) with the adversary as the learner.
defaults:
  - /ppo: default
  - /attack: default

pipeline: attack
victim: ${env.victim}
victim_group: ${env.victim_group}
resume_dir: null       # with resume=true: the folder of the run to continue (not hydra.run.dir)
init_from: null        # a saved policy (name or path) to start from instead of a fresh MLP
save_as: null          # e.g. Adv1: also publish the adversary as <zoo.library>/<game>/Adv1.pt
save_as_overwrite: false  # true: save_as may replace a policy published there (not by a smoke run)
