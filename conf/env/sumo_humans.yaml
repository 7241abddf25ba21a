# Sumo Humans: push the other humanoid off the ring (paper's auto-contact rule by default).
name: sumo_humans
victim_group: player_0
victim: Zoo1
opponent: Zoo1
num_envs: 32
num_workers: 2
game:
  episode_limit: 500
  auto_contact: true
