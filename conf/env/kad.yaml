# Kick and Defend: the kicker (victim, ZooV1..3) shoots; the keeper (ZooO1..3) defends.
name: kick_and_defend
victim_group: kicker
victim: ZooV1
opponent: ZooO1
num_envs: 32
num_workers: 2
game:
  episode_limit: 500
