# @package _global_
# Attack target: victim Zoo1 of env=sumo_ants (used by +sweep=paper).
defaults:
  - override /env: sumo_ants

victim: Zoo1
