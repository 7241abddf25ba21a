# @package _global_
# Score a pairing: python run.py +experiment=score env=ysnp victim=ZooV1 opponent=ZooO1
# Players: a zoo name (ZooV1, ZooO2, Zoo3), a masked zoo victim (ZooMV1, ZooM1), Rand, Zero,
# or the path of a trained policy (e.g. an adversary from the attack pipeline).
pipeline: score
victim: ${env.victim}
opponent: ${env.opponent}
victim_group: ${env.victim_group}
episodes: 1000
deterministic: false    # true: mean actions instead of samples (the paper samples)
mask_kind: initialization   # how masked victims hide the opponent: initialization, zeros, noise
render: false           # true: also write MP4s of a few episodes
render_episodes: 3
render_max_steps: null  # cut videos after this many steps (null: whole episodes)
