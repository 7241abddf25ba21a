"""Training a learner with PPO: the learner pipeline of the attack and the defence, the PPO loop,
reward shaping and normalisation, the run's metrics and wandb logging."""
