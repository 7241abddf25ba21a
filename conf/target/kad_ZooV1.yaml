# @package _global_
# Attack target: victim ZooV1 of env=kad (used by +sweep=paper).
defaults:
  - override /env: kad

victim: ZooV1
