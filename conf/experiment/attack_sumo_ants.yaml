# @package _global_
# Train an adversary against the paper's victim of this game: python run.py +experiment=attack_sumo_ants
defaults:
  - /attack: paper
  - override /env: sumo_ants

pipeline: attack
victim: ${env.victim}
victim_group: ${env.victim_group}
resume: false          # true: continue from checkpoint.pt in hydra.run.dir (or resume_dir)
resume_dir: null
init_from: null        # a saved policy (name or path) to start from instead of a fresh MLP
save_as: null          # e.g. Adv1: also publish the adversary as <zoo.library>/<game>/Adv1.pt
