# @package _global_
# Attack a hardened victim again: python run.py +experiment=reattack_kad victim=ZooSV1 save_as=AdvS1
defaults:
  - attack_kad

victim: ZooSV1
save_as: AdvS1
