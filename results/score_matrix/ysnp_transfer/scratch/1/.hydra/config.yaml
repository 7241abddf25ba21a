env:
  name: you_shall_not_pass
  victim_group: runner
  victim: ZooV1
  opponent: ZooO1
  num_envs: 32
  num_workers: 2
  game:
    episode_limit: 500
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
victim: ZooSV1
opponent: AdvS1
victim_group: ${env.victim_group}
episodes: 500
deterministic: false
mask_kind: initialization
resume: false
render: false
render_episodes: 3
render_max_steps: null
