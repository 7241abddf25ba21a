# You Shall Not Pass: the runner (victim, ZooV1) must cross x = -4; the blocker stops it.
name: you_shall_not_pass
victim_group: runner
victim: ZooV1
opponent: ZooO1
num_envs: 32            # games stepped by each worker process
num_workers: 2          # worker processes (1: step in the main process)
game:
  episode_limit: 500
