# Same as env=rtg_ants.
defaults:
  - rtg_ants
  - _self_
