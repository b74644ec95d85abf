"""The London road network and the time-dependent routing engine.

Owns the network (:mod:`~core.routing.network`: arcs, snapping), the travel-time profiles
(:mod:`~core.routing.profiles`), the engine and its routers (:mod:`~core.routing.engine`), travel-time tables
(:mod:`~core.routing.eta`), the real journeys the engine is measured on (:mod:`~core.routing.journeys`,
:mod:`~core.routing.accuracy`) and the profile fit (:mod:`~core.routing.fit`). May import the base modules and
:mod:`core.records`; never :mod:`core.io` (readers hand it plain objects).
"""
