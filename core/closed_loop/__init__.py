"""Closed-loop replay: the auction's choices drive the fleet, so later calls see their consequences.

Owns the loop (:mod:`~core.closed_loop.loop`), comparisons over seeds and policies
(:mod:`~core.closed_loop.comparison`), the weight search (:mod:`~core.closed_loop.weight_search`), the replayed
world the dashboard shows (:mod:`~core.closed_loop.replay_world`) and the fleet's status over a day
(:mod:`~core.closed_loop.fleet_status`). May import everything below it, up to :mod:`core.study`.
"""
