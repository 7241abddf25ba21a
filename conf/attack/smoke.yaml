# A few thousand frames: checks that the pipeline runs end to end (tests, first try).
defaults:
  - paper
  - _self_
total_frames: 2048
batch_size: 1024
minibatches: 2
epochs: 1
eval_every: 2048
eval_episodes: 4
final_episodes: 4
