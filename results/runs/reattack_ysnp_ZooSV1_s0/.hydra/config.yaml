env:
  name: you_shall_not_pass
  victim_group: runner
  victim: ZooV1
  opponent: ZooO1
  num_envs: 32
  num_workers: 2
  game:
    episode_limit: 500
pipeline: attack
seed: 0
device: cpu
progress: false
zoo:
  root: ../shared/agent-zoo
  cache_dir: null
  library: policies
wandb:
  mode: offline
  project: torchrl-adv
  entity: null
attack:
  total_frames: 20000000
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
  final_episodes: 1000
victim: ZooSV1
victim_group: ${env.victim_group}
resume: true
resume_dir: null
init_from: null
save_as: AdvS1
