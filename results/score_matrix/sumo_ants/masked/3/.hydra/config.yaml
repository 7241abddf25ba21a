env:
  name: sumo_ants
  victim_group: player_0
  victim: Zoo1
  opponent: Zoo1
  num_envs: 32
  num_workers: 2
  game:
    episode_limit: 500
    auto_contact: true
pipeline: score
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
victim: ZooM4
opponent: Zoo1
victim_group: ${env.victim_group}
episodes: 1000
deterministic: false
mask_kind: initialization
resume: true
render: false
render_episodes: 3
render_max_steps: null
