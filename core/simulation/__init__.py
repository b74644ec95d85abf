"""The fleet simulation and the synthetic London year it writes.

Owns the discrete-event loop (:mod:`~core.simulation.events`, with its decision epochs, move-up and waiting-call
events in :mod:`~core.simulation.epochs`, :mod:`~core.simulation.move_up` and :mod:`~core.simulation.waiting`), its
state (:mod:`~core.simulation.state`) and model types
(:mod:`~core.simulation.model`), the true positions of idle vehicles a simulation recorded
(:mod:`~core.simulation.true_positions`) and the generator of the synthetic year (:mod:`~core.simulation.synth`).
May import everything below it: base, :mod:`core.records`, :mod:`core.routing`, :mod:`core.io` and
:mod:`core.dispatch`.
"""
