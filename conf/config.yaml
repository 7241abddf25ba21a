# torchrl-adv: every pipeline is `python run.py +experiment=<name>` (see conf/experiment/).
defaults:
  - _self_
  # The game: env=<name or alias> (ysnp / you_shall_not_pass, kad / kick_and_defend,
  # sumo_humans, sumo_ants, rtg_humans / run_to_goal_humans, rtg_ants / run_to_goal_ants). Each
  # option is made from the game registry (torchrl_adv/envs/games.py; settings.env_option):
  # env.name, env.victim_group (the paper's victim), env.victim and env.opponent (the zoo's
  # default players) and env.game, the game's own options (Sumo: auto_contact: true).
  - env: ysnp

env:                    # the settings every game shares; the one place that chooses how the
                        # games are stepped
  num_envs: 32          # games stepped by each worker process
  num_workers: 2        # worker processes (1: step in the main process)
  backend: batch        # batch: mujoco.batch on env.nthread threads; loop: one MjData per game
  nthread: null         # physics threads per process; null: the machine's share of each
                        # process (2 with one process, 1 each with env.num_workers > 1)
  game:
    episode_limit: 500  # control steps before the time limit decides the game

pipeline: null          # set by the experiment
seed: 0
device: cpu             # cuda puts the networks and the PPO updates on a GPU
progress: true          # tqdm progress bars
# The run folder (hydra.run.dir) of a run that has results there already (README: "Runs and
# their folders"): without either flag it is refused.
resume: false           # true: continue that run (the same config, up to the keys that may
                        # change), or keep its results if it is finished
overwrite: false        # true: delete its results and start over

zoo:
  root: null            # a local agent-zoo folder (offline); null: download cache
  cache_dir: null       # default ~/.cache/torchrl_adv/agent-zoo (or $TORCHRL_ADV_ZOO_CACHE)
  library: policies     # named trained policies: <library>/<game>/<name>.pt (Adv1, ZooSV1, ...)
  architecture: null    # a TorchRL actor's saved state dict as a player: its network, e.g.
                        # {num_cells: [64, 64], activation: tanh, distribution: tanh_normal}
                        # (torchrl_adv/modules/torchrl_policy.py, docs/foreign_games.md)

wandb:
  mode: offline         # set to online to sync runs to wandb.ai
  project: torchrl-adv
  entity: null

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
