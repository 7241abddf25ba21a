seed: 0
device: cpu
progress: false
resume: false
overwrite: false
env:
  num_envs: 32
  num_workers: 2
  backend: batch
  nthread: null
  warp_device: null
  game:
    episode_limit: 500
  name: kick_and_defend
  victim_group: kicker
  victim: ZooV1
  opponent: ZooO1
zoo:
  root: ../shared/agent-zoo
  cache_dir: null
  library: policies
  architecture: null
wandb:
  mode: offline
  project: torchrl-adv
  entity: null
victim: ZooV2
victim_group: ${env.victim_group}
normal_opponent: ZooO2
opponents:
- ZooO1
- Rand
- Zero
- Adv2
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
  perplexity: 250.0
  per_opponent: 1000
pipeline: activations
