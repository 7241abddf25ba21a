# PPO as in the paper (appendix A of Gleave et al. 2020). The schema (every key and its type)
# is TrainingSettings in torchrl_adv/pipelines/settings.py: a key it lacks is an error.
defaults:
  - schema
  - _self_

total_frames: 20_000_000
batch_size: 16384
minibatches: 4
epochs: 4
lr: 3.0e-4
anneal_lr: false
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
clip_value: true
max_grad_norm: 0.5
entropy_coef: 0.0
value_coef: 0.5
hidden_sizes: [64, 64]
eval_every: 1_000_000     # frames between evaluations against the victim
eval_episodes: 200
final_episodes: 1000      # final score of the trained adversary (0: skip)
# Reward shaping of the adversary (torchrl_adv/pipelines/shaping.py); none in the paper.
shaping: null             # null, victim_value, dense_anneal, or [victim_value, dense_anneal]
shaping_coef: 1.0         # victim_value: F = coef * (gamma * Phi(s') - Phi(s)), Phi = -V_victim
shaping_value: normalized # victim_value: the victim's value before (normalized) or after (raw)
                          # its return filter
dense_anneal_frames: 5_000_000  # dense_anneal: frames over which the dense reward fades out
dense_scale: 1000.0       # dense_anneal: the dense reward is divided by this
