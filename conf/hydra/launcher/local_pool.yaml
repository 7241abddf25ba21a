# Run the jobs of a multirun in a local process pool (joblib). Each job starts its own
# env.num_workers collector processes: keep n_jobs * env.num_workers near the core count.
defaults:
  - joblib

n_jobs: 1
backend: loky
