# What only the attack has: the adversary's reward shaping (torchrl_adv/pipelines/shaping.py);
# none in the paper, none by default. PPO is the ppo group (conf/ppo/). The schema is
# AttackSettings in torchrl_adv/pipelines/settings.py: a key it lacks is an error.
defaults:
  - schema
  - _self_

shaping: null             # null, victim_value, dense_anneal, or [victim_value, dense_anneal]
shaping_coef: 1.0         # victim_value: F = coef * (gamma * Phi(s') - Phi(s)), Phi = -V_victim
shaping_value: normalized # victim_value: the victim's value before (normalized) or after (raw)
                          # its return filter
dense_anneal_frames: 5_000_000  # dense_anneal: frames over which the dense reward fades out
dense_scale: 1000.0       # dense_anneal: the dense reward is divided by this
