# @package _global_
# Activation analysis of a victim: python run.py +experiment=activations env=ysnp \
#   opponents=[ZooO1,Rand,Zero,path/to/adversary.pt]
# Its settings: victim and normal_opponent (the env's: the GMM is fitted on the victim's
# activations against it), opponents ([Rand, Zero]: also scored; the normal opponent is added if
# missing), timesteps (20000 per opponent, whole episodes), gmm (components [5, 10, 20, 40, 80],
# covariances [full, diag], max_iter 200, criterion validation or bic: how the number of
# components is chosen), tsne (perplexity 250, per_opponent 1000 random timesteps of each
# opponent). Defaults, types and ranges: ActivationsSettings in torchrl_adv/pipelines/settings.py.
defaults:
  - override /settings@_here_: activations
  - _self_

pipeline: activations
