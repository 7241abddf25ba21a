# torchrl-adv: every pipeline is `python run.py +experiment=<name>` (see conf/experiment/).
# The YAML selects and overrides; every setting's default, type, range and meaning is a field of
# a dataclass in torchrl_adv/pipelines/settings.py (RunSettings: seed, device, progress, resume,
# overwrite, env, zoo, wandb, victim; each pipeline's own: ScoreSettings, AttackRunSettings, ...).
# See the whole composed config of a run with: python run.py +experiment=<name> --cfg job
defaults:
  # seed 0, device cpu, progress bars, resume / overwrite false (README: "Runs and their
  # folders"), env (2 worker processes x 32 games, the batch physics backend, 500-step
  # episodes), zoo (root null: the download cache; library: policies), wandb offline
  - settings@_here_: run
  - _self_
  # The game: env=<name or alias> (ysnp / you_shall_not_pass, kad / kick_and_defend,
  # sumo_humans, sumo_ants, rtg_humans / run_to_goal_humans, rtg_ants / run_to_goal_ants). Each
  # option is made from the game registry (torchrl_adv/envs/games.py; settings.env_option):
  # env.name, env.victim_group (the paper's victim), env.victim and env.opponent (the zoo's
  # default players) and env.game, the game's own options (Sumo: auto_contact: true).
  - env: ysnp

pipeline: null          # set by the experiment

hydra:
  callbacks:
    # The run folder, and every job of a multirun, checked before the first job starts.
    check_before_start:
      _target_: torchrl_adv.pipelines.runs.checks.CheckBeforeStart
  run:
    dir: outputs/${pipeline}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${pipeline}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  # .hydra/ is written by the pipelines once the run folder is theirs (a refused run must not
  # replace the config of the run it would have overwritten): torchrl_adv/pipelines/runs/folders.py
  output_subdir: null
  # run.log spells paths relative to the project, as every run file does (runs.portable)
  job_logging:
    formatters:
      portable:
        (): torchrl_adv.pipelines.runs.files.PortableFormatter
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      file:
        formatter: portable
