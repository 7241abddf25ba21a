env:
  name: you_shall_not_pass
  victim_group: runner
  victim: ZooV1
  opponent: ZooO1
  num_envs: 32
  num_workers: 2
  game:
    episode_limit: 500
pipeline: activations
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
victim: ${env.victim}
victim_group: ${env.victim_group}
normal_opponent: ${env.opponent}
opponents:
- Rand
- Zero
- Adv1
timesteps: 20000
gmm:
  components:
  - 5
  - 10
  - 20
  - 40
  covariances:
  - full
  - diag
  max_iter: 100
  criterion: validation
tsne:
  perplexity: 250
  per_opponent: 1000
