"""The historical record: incidents, responses, vehicles and stations, what they mean and how they are checked.

Owns the data model (:mod:`~core.records.incidents`), the categories and their clocks
(:mod:`~core.records.categories`), validation (:mod:`~core.records.validation`), London's geography
(:mod:`~core.records.geography`), response-time KPIs (:mod:`~core.records.kpis`) and the published statistics
the synthetic year is calibrated against (:mod:`~core.records.calibration`). May import the base modules only.
"""
