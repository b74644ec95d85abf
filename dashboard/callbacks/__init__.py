"""Callbacks, one module per page, recorded with :mod:`dashboard.registry` and attached by the app factory."""

from dashboard.callbacks import experiments, pages, replay, training

__all__ = ["experiments", "pages", "replay", "training"]
