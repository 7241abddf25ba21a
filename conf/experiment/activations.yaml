# @package _global_
# Activation analysis of a victim: python run.py +experiment=activations env=ysnp \
#   opponents=[ZooO1,Rand,Zero,path/to/adversary.pt]
pipeline: activations
victim: ${env.victim}
victim_group: ${env.victim_group}
normal_opponent: ${env.opponent}   # the GMM is fitted on activations against this opponent
opponents: [Rand, Zero]            # also scored (the normal opponent is added if missing)
timesteps: 20000                   # per opponent, whole episodes
gmm:
  components: [5, 10, 20, 40, 80]
  covariances: [full, diag]
  max_iter: 200
  criterion: validation            # or bic: how the number of components is chosen
tsne:
  perplexity: 250
  per_opponent: 1000               # random timesteps of each opponent in the embedding
