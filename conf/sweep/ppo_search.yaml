# @package _global_
# The paper's hyperparameter search (appendix A) with Optuna's random sampler, 100 samples:
#   python run.py -m +experiment=attack_kad +sweep=ppo_search [ppo.collector.total_frames=...]
# Each trial's objective is the adversary's final win rate against the victim; Optuna reports
# the best configuration at the end (optimization_results.yaml in the sweep folder).
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: random

ppo_search:            # the search ranges (paper, appendix A)
  frames_per_batch: [2048, 65536]
  minibatches: [1, 128]
  epochs: [1, 11]
  lr: [1.0e-5, 1.0e-2]

hydra:
  sweeper:
    direction: maximize
    study_name: ppo_search
    n_trials: 100
    n_jobs: 1
    sampler:
      seed: 0
    params:
      ppo.collector.frames_per_batch: tag(log, int(interval(${ppo_search.frames_per_batch[0]}, ${ppo_search.frames_per_batch[1]})))
      ppo.optim.minibatches: tag(log, int(interval(${ppo_search.minibatches[0]}, ${ppo_search.minibatches[1]})))
      ppo.optim.epochs: int(interval(${ppo_search.epochs[0]}, ${ppo_search.epochs[1]}))
      ppo.optim.lr: tag(log, interval(${ppo_search.lr[0]}, ${ppo_search.lr[1]}))
