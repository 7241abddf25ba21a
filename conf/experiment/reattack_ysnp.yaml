# @package _global_
# Attack a hardened victim again: python run.py +experiment=reattack_ysnp victim=ZooSV1 save_as=AdvS1
# From scratch as in the paper; init_from=Adv1 starts from the original adversary instead.
defaults:
  - attack_ysnp

victim: ZooSV1
save_as: AdvS1
