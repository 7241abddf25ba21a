hydra:
  run:
    dir: outputs/${pipeline}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/score_matrix/sumo_ants/adversary_masked
    subdir: ${hydra.job.num}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      victim: Zoo1,Zoo2,Zoo3,Zoo4,ZooM1,ZooM2,ZooM3,ZooM4
      opponent: Zoo1,Zoo2,Zoo3,Zoo4,Rand,Zero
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
    merge_scores:
      _target_: torchrl_adv.pipelines.reports.score_matrix.MergeScores
    check_before_start:
      _target_: torchrl_adv.pipelines.runs.checks.CheckBeforeStart
  env: {}
  mode: MULTIRUN
  searchpath: []
  output_subdir: null
  overrides:
    hydra:
    - hydra.sweep.dir=results/score_matrix/sumo_ants/adversary_masked
    - hydra.mode=MULTIRUN
    task:
    - victim=ZooM2
    - opponent=Adv1
    - +experiment=score_matrix_sumo_ants
    - episodes=1000
    - zoo.root=../shared/agent-zoo
    - progress=False
    - resume=True
  job:
    name: run
    chdir: false
    override_dirname: +experiment=score_matrix_sumo_ants,episodes=1000,opponent=Adv1,progress=False,resume=True,victim=ZooM2,zoo.root=../shared/agent-zoo
    id: '1'
    num: 1
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: .
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: results/score_matrix/sumo_ants/adversary_masked/1
    choices:
      experiment: score_matrix_sumo_ants
      env: sumo_ants
      settings@_global_: score
      hydra/env: default
      hydra/callbacks: merge_scores
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
