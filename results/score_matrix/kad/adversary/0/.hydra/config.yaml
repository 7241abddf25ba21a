env:
  num_envs: 32
  num_workers: 2
  backend: batch
  nthread: null
  game:
    episode_limit: 500
  name: kick_and_defend
  victim_group: kicker
  victim: ZooV1
  opponent: ZooO1
pipeline: score
seed: 0
device: cpu
progress: false
resume: true
overwrite: false
zoo:
  root: ../shared/agent-zoo
  cache_dir: null
  library: policies
  architecture: null
wandb:
  mode: offline
  project: torchrl-adv
  entity: null
victim: ZooV1
opponent: Adv1
victim_group: ${env.victim_group}
episodes: 1000
deterministic: false
mask_kind: initialization
render: false
render_episodes: 3
render_max_steps: null
