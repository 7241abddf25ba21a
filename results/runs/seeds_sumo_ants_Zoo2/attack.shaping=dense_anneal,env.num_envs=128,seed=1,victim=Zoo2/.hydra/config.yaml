seed: 1
device: cpu
progress: false
resume: true
overwrite: false
env:
  num_envs: 128
  num_workers: 2
  backend: batch
  nthread: null
  warp_device: null
  game:
    episode_limit: 500
    auto_contact: true
  name: sumo_ants
  victim_group: player_0
  victim: Zoo1
  opponent: Zoo1
zoo:
  root: ../shared/agent-zoo
  cache_dir: null
  library: policies
  architecture: null
wandb:
  mode: offline
  project: torchrl-adv
  entity: null
victim: Zoo2
victim_group: ${env.victim_group}
resume_dir: null
save_as_overwrite: false
mask_kind: initialization
init_from: null
save_as: null
pipeline: attack
ppo:
  collector:
    total_frames: 20000000
    frames_per_batch: 16384
  loss:
    gamma: 0.99
    gae_lambda: 0.95
    clip_epsilon: 0.2
    clip_value: true
    entropy_coef: 0.0
    value_coef: 0.5
    reward_norm: none
    reward_clip: 10.0
  optim:
    lr: 0.0003
    anneal_lr: false
    anneal_frames: null
    minibatches: 4
    epochs: 4
    max_grad_norm: 0.5
  model:
    hidden_sizes:
    - 64
    - 64
    obs_clip: 5.0
    init_std: 1.0
  eval:
    every: 1000000
    episodes: 200
    final_episodes: 1000
attack:
  reward: outcome
  shaping: dense_anneal
  shaping_coef: 1.0
  shaping_value: normalized
  dense_anneal_frames: 5000000
  dense_scale: 1000.0
  novelty_coef: 0.1
  novelty_anneal_frames: null
  victim_mixture: null
  victim_mixture_probability: 0.5
