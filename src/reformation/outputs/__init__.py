"""Writing runs to disk (:mod:`reformation.outputs.save`) and their figures (:mod:`reformation.outputs.figures`)."""

from reformation.outputs.figures import save_figures

__all__ = ["save_figures"]
