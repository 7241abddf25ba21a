# @package _global_
# Fine-tune the victim of a game against an adversary, published as ZooSV1 (the game is an
# override; defend_ysnp, defend_kad, defend_dual_* pick the game and the mode):
#   python run.py +experiment=defend env=ysnp defence.adversary=Adv1
# The learner pipeline (torchrl_adv/pipelines/training/learner.py) with the victim as the learner.
defaults:
  - /ppo: default          # the same PPO settings as the attack

pipeline: defend
victim: ${env.victim}
victim_group: ${env.victim_group}
defence:
  mode: single             # single: the adversary only; dual: a coin per episode picks the opponent
  adversary: Adv1         # a library name or a path
  zoo_opponent: ${env.opponent}
  adversary_probability: 0.5   # dual mode: chance that an episode is played against the adversary
  reward: sparse          # sparse: +1 win / -1 loss or tie; game: the game's goal + dense reward
  save_as: ZooSV1          # published as <zoo.library>/<game>/ZooSV1.pt (null: not published)
save_as_overwrite: false   # true: defence.save_as may replace a policy published there (not by
                           # a smoke run)
resume_dir: null       # with resume=true: the folder of the run to continue (not hydra.run.dir)
