"""Callbacks, one module per page, recorded with :mod:`dashboard.registry` and attached by the app factory."""

from dashboard.callbacks import comparison, experiments, live, pages, replay, trainer, training, world

__all__ = ["comparison", "experiments", "live", "pages", "replay", "trainer", "training", "world"]
