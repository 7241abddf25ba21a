# @package _global_
# Attack target: victim ZooV3 of env=kad (used by +sweep=paper).
defaults:
  - override /env: kad

victim: ZooV3
