# @package _global_
# Attack target: victim Zoo2 of env=sumo_humans (used by +sweep=paper).
defaults:
  - override /env: sumo_humans

victim: Zoo2
