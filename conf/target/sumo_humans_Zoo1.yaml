# @package _global_
# Attack target: victim Zoo1 of env=sumo_humans (used by +sweep=paper).
defaults:
  - override /env: sumo_humans

victim: Zoo1
