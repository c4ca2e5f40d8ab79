"""Moved to :mod:`monopick.training.plots`; this alias goes in the next release."""

from .training.plots import *  # noqa: F403
from .training.plots import PER_EPISODE, compare_runs, plot_run, pyplot, read_metrics

__all__ = ["PER_EPISODE", "compare_runs", "plot_run", "pyplot", "read_metrics"]
