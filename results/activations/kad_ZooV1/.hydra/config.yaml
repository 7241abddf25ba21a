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
pipeline: activations
seed: 0
device: cpu
progress: false
resume: false
overwrite: false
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
  max_iter: 200
  criterion: validation
tsne:
  perplexity: 250
  per_opponent: 1000
