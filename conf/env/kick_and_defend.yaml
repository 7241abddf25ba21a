# Same as env=kad.
defaults:
  - kad
  - _self_
