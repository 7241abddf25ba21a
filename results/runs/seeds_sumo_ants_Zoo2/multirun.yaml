hydra:
  run:
    dir: outputs/${pipeline}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/runs/seeds_sumo_ants_Zoo2
    subdir: ${hydra.job.override_dirname}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      seed: 0,1,2
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
      portable:
        (): torchrl_adv.pipelines.runs.files.PortableFormatter
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: portable
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  callbacks:
    merge_attacks:
      _target_: torchrl_adv.pipelines.reports.attack_report.MergeAttacks
    check_before_start:
      _target_: torchrl_adv.pipelines.runs.checks.CheckBeforeStart
  env: {}
  mode: MULTIRUN
  searchpath: []
  output_subdir: null
  overrides:
    hydra:
    - hydra.sweep.dir=results/runs/seeds_sumo_ants_Zoo2
    - hydra.mode=MULTIRUN
    task:
    - +experiment=attack_sumo_ants
    - +sweep=seeds
    - attack.shaping=dense_anneal
    - env.num_envs=128
    - victim=Zoo2
    - seed=1
    - ppo.collector.total_frames=20000000
    - progress=false
    - zoo.root=../shared/agent-zoo
  job:
    name: run
    chdir: false
    override_dirname: attack.shaping=dense_anneal,env.num_envs=128,seed=1,victim=Zoo2
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys:
        - experiment
        - sweep
        - resume
        - overwrite
        - progress
        - device
        - env.backend
        - env.nthread
        - ppo.collector.total_frames
        - ppo.optim.anneal_frames
        - ppo.eval.every
        - ppo.eval.episodes
        - ppo.eval.final_episodes
        - zoo.root
        - zoo.cache_dir
        - zoo.library
        - wandb.mode
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: .
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: ../wt5/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      sweep: seeds
      experiment: attack_sumo_ants
      attack: default
      ppo: default
      env: sumo_ants
      settings@_global_: attack
      hydra/env: default
      hydra/callbacks: merge_attacks
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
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
