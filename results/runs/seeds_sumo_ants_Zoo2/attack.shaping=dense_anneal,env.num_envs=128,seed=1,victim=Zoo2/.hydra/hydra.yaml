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
    - seed=1
    - +experiment=attack_sumo_ants
    - +sweep=seeds
    - attack.shaping=dense_anneal
    - env.num_envs=128
    - victim=Zoo2
    - ppo.collector.total_frames=20000000
    - progress=False
    - zoo.root=../shared/agent-zoo
  job:
    name: run
    chdir: false
    override_dirname: attack.shaping=dense_anneal,env.num_envs=128,seed=1,victim=Zoo2
    id: '0'
    num: 0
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
    output_dir: results/runs/seeds_sumo_ants_Zoo2/attack.shaping=dense_anneal,env.num_envs=128,seed=1,victim=Zoo2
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
