# A few thousand frames: checks that the pipeline runs end to end (tests, first try).
defaults:
  - default
  - _self_

collector:
  total_frames: 2048
  frames_per_batch: 1024
optim:
  minibatches: 2
  epochs: 1
eval:
  every: 2048
  episodes: 4
  final_episodes: 4
