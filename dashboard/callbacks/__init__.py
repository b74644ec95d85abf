"""Callbacks, one module per page, recorded with :mod:`dashboard.registry` and attached by the app factory."""

from dashboard.callbacks import comparison, experiments, pages, replay, training, world

__all__ = ["comparison", "experiments", "pages", "replay", "training", "world"]
