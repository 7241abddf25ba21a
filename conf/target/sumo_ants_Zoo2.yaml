# @package _global_
# Attack target: victim Zoo2 of env=sumo_ants (used by +sweep=paper).
defaults:
  - override /env: sumo_ants

victim: Zoo2
