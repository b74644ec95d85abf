"""The study's method and Bluelight's answer to it: how many seconds the auction would have saved, and how sure.

Owns the idle-fleet estimate (:mod:`~core.study.idle`), the evaluation of calls (:mod:`~core.study.evaluation`),
experiments and their statistics (:mod:`~core.study.experiments`, :mod:`~core.study.stats`), the controls
(:mod:`~core.study.negative_control`), sensitivity sweeps (:mod:`~core.study.sensitivity`) and one call's
breakdown (:mod:`~core.study.call_detail`). May import everything below it, up to :mod:`core.simulation`.
"""
