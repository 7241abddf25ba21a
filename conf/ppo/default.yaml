# PPO as in the paper (appendix A of Gleave et al. 2020), for the attack and the defence alike:
# 20M frames in batches of 16384, 4 epochs of 4 minibatches, Adam lr 3e-4, gamma 0.99, GAE
# lambda 0.95, clip 0.2, value coef 0.5, entropy 0, grad norm 0.5, a 64 x 64 tanh MLP (its
# actions' std 1 at first, as stable-baselines'), an evaluation every 1M frames (200 episodes)
# and a final score of 1000.
# The values, types, ranges and meaning of every key are PPOConfig's, in
# torchrl_adv/pipelines/settings.py (the schema): this option selects them, and a key the
# schema lacks is an error. Other options (smoke.yaml) override some of them.
defaults:
  - schema
  - _self_
