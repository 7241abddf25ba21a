seed: 0
device: cpu
progress: false
resume: true
overwrite: false
env:
  num_envs: 32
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
opponent: Adv1
episodes: 1000
deterministic: false
mask_kind: initialization
render: false
render_episodes: 3
render_max_steps: null
pipeline: score
