"""Matplotlib without a display (figures are written to files): ``from .plotting import plt``."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt

__all__ = ["plt"]
