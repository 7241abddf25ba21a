# PPO as in the paper (appendix A of Gleave et al. 2020), for the attack and the defence alike.
# The schema (every key, its type and range) is PPOConfig in torchrl_adv/pipelines/settings.py:
# a key it lacks is an error; its defaults are these values.
defaults:
  - schema
  - _self_

collector:
  total_frames: 20_000_000
  frames_per_batch: 16384   # rounded to whole steps of every game (env.num_envs x num_workers)
loss:                       # TorchRL's ClipPPOLoss and GAE
  gamma: 0.99
  gae_lambda: 0.95
  clip_epsilon: 0.2
  clip_value: true
  entropy_coef: 0.0         # the entropy is logged; it enters the loss only when positive
  value_coef: 0.5
  reward_norm: none         # return_std: rewards / running std of the discounted return, clipped
  reward_clip: 10.0         #   at +-reward_clip, updated every step (the original code's VecNormalize)
optim:                      # Adam, epochs of shuffled minibatches over each batch
  lr: 3.0e-4
  anneal_lr: false          # true: lr decays linearly to 0 at anneal_frames
  anneal_frames: null       #   (null: at total_frames, which then may not change on resume)
  minibatches: 4
  epochs: 4
  max_grad_norm: 0.5
model:
  hidden_sizes: [64, 64]    # a fresh adversary's tanh MLP
  obs_clip: 5.0             # its observation normaliser's clip (the zoo's 5; VecNormalize: 10)
eval:
  every: 1_000_000          # frames between evaluations against the evaluation opponents
  episodes: 200
  final_episodes: 1000      # the final score of the trained learner, per opponent (0: skip)
