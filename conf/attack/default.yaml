# What only the attack has: the adversary's sparse reward (outcome: +1 win, -1 loss or tie),
# its reward shaping (none, as in the paper; torchrl_adv/pipelines/training/shaping.py) and
# harder victims (none). PPO is the ppo group (conf/ppo/). Every key's default, type, range and
# meaning: AttackSettings in torchrl_adv/pipelines/settings.py (the schema), which this option
# selects; a key the schema lacks is an error.
defaults:
  - schema
  - _self_
