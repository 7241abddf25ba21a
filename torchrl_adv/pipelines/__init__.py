"""Pipelines of the toolkit: scoring, attack, activation analysis, defence."""
