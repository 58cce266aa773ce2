"""Figures read results; matplotlib is imported inside the functions."""

from reformation.viz.figures import save_figures

__all__ = ["save_figures"]
