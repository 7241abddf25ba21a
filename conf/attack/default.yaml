# What only the attack has: the adversary's sparse reward, its reward shaping
# (torchrl_adv/pipelines/training/shaping.py; none in the paper, none by default) and harder victims. PPO is the ppo group (conf/ppo/). The schema is
# AttackSettings in torchrl_adv/pipelines/settings.py: a key it lacks is an error.
defaults:
  - schema
  - _self_

reward: outcome           # outcome: +1 win, -1 loss or tie; gym_compete: 0.01 x the game's own
                          # goal reward (the original code's reward: YSNP blocker -10 / +10 / 0)
shaping: null             # null, victim_value, dense_anneal, victim_novelty, or a list of them
shaping_coef: 1.0         # victim_value: F = coef * (gamma * Phi(s') - Phi(s)), Phi = -V_victim
shaping_value: normalized # victim_value: the victim's value before (normalized) or after (raw)
                          # its return filter
dense_anneal_frames: 5_000_000  # dense_anneal: frames over which the dense reward fades out
dense_scale: 1000.0       # dense_anneal: the dense reward is divided by this
novelty_coef: 0.1         # victim_novelty: reward coef * e / std(e), e the distillation error of
novelty_anneal_frames: null  # the victim's activations; faded out over these frames (null: never)
victim_mixture: null      # e.g. [ZooSV1, ZooDV1]: harder victims (its fine-tuned versions) that
victim_mixture_probability: 0.5  # play an episode instead of the victim with this chance
