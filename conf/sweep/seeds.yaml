# @package _global_
# Seeds as an axis: one attack, several seeds, run after run (or on a launcher), merged at the end
# into mean +- spread curves and a table at 1 / 2 / 5 / 10 / 20M frames (attack_report.py):
#   python run.py -m +experiment=attack_ysnp +sweep=seeds attack.shaping=null,victim_value
# Each run's folder is named by its overrides (attack.shaping=victim_value,seed=1), so the same
# command with a larger ppo.collector.total_frames continues every run from its checkpoint.
defaults:
  - override /hydra/callbacks: merge_attacks

resume: true
hydra:
  sweep:
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        # keys that may change when a run is continued (pipelines/runs/identity.py MAY_CHANGE_ON_RESUME)
        exclude_keys: [experiment, sweep, resume, overwrite, progress, device, env.backend, env.nthread,
                       ppo.collector.total_frames, ppo.optim.anneal_frames, ppo.eval.every, ppo.eval.episodes,
                       ppo.eval.final_episodes, zoo.root, zoo.cache_dir, zoo.library,
                       wandb.mode]
  sweeper:
    params:
      seed: 0,1,2
