"""Reports over many runs: score matrices, the attack report, their statistics and plots, and the
Hydra callbacks that merge a multirun."""
