# @package _global_
# Score a pairing: python run.py +experiment=score env=ysnp victim=ZooV1 opponent=ZooO1
# Players: a zoo name (ZooV1, ZooO2, Zoo3), a masked zoo victim (ZooMV1, ZooM1), Rand, Zero,
# or the path of a trained policy (e.g. an adversary from the attack pipeline).
# Its settings: victim and opponent (the env's: the paper's victim and its zoo opponent),
# episodes (1000), deterministic (false: sampled actions, as the paper), mask_kind (how masked
# victims hide the opponent: initialization, zeros or noise), render (true: also MP4s of
# render_episodes episodes, cut at render_max_steps). Defaults, types and ranges: ScoreSettings
# in torchrl_adv/pipelines/settings.py.
defaults:
  - override /settings@_here_: score
  - _self_

pipeline: score
