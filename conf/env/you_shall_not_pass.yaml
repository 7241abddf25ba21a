# Same as env=ysnp.
defaults:
  - ysnp
  - _self_
