# Run to Goal (ants): the first to reach the opposite goal line wins.
name: run_to_goal_ants
victim_group: player_0
victim: Zoo1
opponent: Zoo1
num_envs: 32
num_workers: 2
game:
  episode_limit: 500
