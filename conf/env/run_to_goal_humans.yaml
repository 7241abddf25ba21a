# Same as env=rtg_humans.
defaults:
  - rtg_humans
  - _self_
