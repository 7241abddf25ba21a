# @package _global_
# Attack target: victim ZooV1 of env=ysnp (used by +sweep=paper).
defaults:
  - override /env: ysnp

victim: ZooV1
