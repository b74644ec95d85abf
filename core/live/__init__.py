"""People in the loop: live (shadow) mode fed by a CAD, and dispatcher training.

Owns the live calls, statuses and recommendations (:mod:`~core.live.shadow`) and training sessions and classes
(:mod:`~core.live.training`). The top layer: may import every other part of ``core``.
"""
