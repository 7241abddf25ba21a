env:
  backend: batch
  nthread: null
  name: you_shall_not_pass
  victim_group: runner
  victim: ZooV1
  opponent: ZooO1
  num_envs: 32
  num_workers: 2
  game:
    episode_limit: 500
pipeline: attack
seed: 1
device: cpu
progress: false
resume: true
overwrite: false
zoo:
  root: /work/shared/agent-zoo
  cache_dir: null
  library: policies
wandb:
  mode: offline
  project: torchrl-adv
  entity: null
attack:
  total_frames: 1000000
  batch_size: 16384
  minibatches: 4
  epochs: 4
  lr: 0.0003
  anneal_lr: false
  gamma: 0.99
  gae_lambda: 0.95
  clip_epsilon: 0.2
  clip_value: true
  max_grad_norm: 0.5
  entropy_coef: 0.0
  value_coef: 0.5
  hidden_sizes:
  - 64
  - 64
  eval_every: 1000000
  eval_episodes: 200
  final_episodes: 0
  shaping: null
  shaping_coef: 1.0
  shaping_value: normalized
  dense_anneal_frames: 5000000
  dense_scale: 1000.0
victim: ${env.victim}
victim_group: ${env.victim_group}
resume_dir: null
init_from: null
save_as: null
