"""Synthetic demand: when calls come, where from, how urgent, and every random quantity of each call.

Each random quantity has its own stream (``streams`` is a dict of generators spawned from one seed), so changing
one distribution does not shift the others (JEMSS's ``DistrRng`` idea). All draws are vectorised per run.
"""

from __future__ import annotations

from datetime import date, timedelta

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.bundled import bundled_path
from core.clock import LONDON_TZ
from core.coords import to_bng, to_wgs84
from core.records.geography import Geography
from core.routing.network import RoadNetwork
from core.simulation.synth.config import PLANS, SynthConfig

__all__ = ["INCIDENT_COLUMNS", "STREAMS", "category_a_by_day", "demand_points", "make_calls", "streams_of"]

INCIDENT_COLUMNS = [
    "incident_id",
    "call_time",
    "lat",
    "lon",
    "category",
    "chief_complaint",
    "ccg",
    "category_time",
    "chief_complaint_time",
]
"""The columns of :func:`make_calls` that make the incidents table."""

STREAMS = (
    "daily",
    "times",
    "where",
    "category",
    "complaint",
    "plan",
    "handling",
    "determined",
    "scene",
    "convey",
    "handover",
    "hospital",
    "fleet",
    "simulation",
    "dispatcher",
    "handover_delay",
    "handover_site",
    "off_road",
    "complaint_time",
)
"""The named random streams of a generation run, one per random quantity (a new one goes last: the streams before
it then draw as they did)."""

_MAX_SNAP_M = 1_000.0


def _fire_points() -> npt.NDArray[np.float64]:
    path = bundled_path("lfb_dwelling_fire_locations_2009_2024.csv.gz")
    xy = pd.read_csv(path).dropna().to_numpy(dtype=float)
    return xy


def demand_points(
    n: int, config: SynthConfig, geo: Geography, net: RoadNetwork, rng: np.random.Generator
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``n`` call locations (lat, lon) on the 100 m grid, inside London and near a road (config "spatial")."""
    d = config.demand
    fires = _fire_points()
    node_x, node_y = to_bng(net.node_lat, net.node_lon)
    lat_out, lon_out = np.empty(0), np.empty(0)
    while len(lat_out) < n:
        m = int((n - len(lat_out)) * 1.1) + 16
        from_fires = rng.random(m) < d.spatial_fire_share
        pick_f = fires[rng.integers(0, len(fires), m)]
        pick_n = rng.integers(0, net.n_nodes, m)
        x = np.where(from_fires, pick_f[:, 0], node_x[pick_n])
        y = np.where(from_fires, pick_f[:, 1], node_y[pick_n])
        r = d.jitter_m * np.sqrt(rng.random(m))
        a = rng.random(m) * 2 * np.pi
        x = np.round((x + r * np.cos(a)) / d.grid_m) * d.grid_m
        y = np.round((y + r * np.sin(a)) / d.grid_m) * d.grid_m
        lat, lon = to_wgs84(x, y)
        ok = (geo.ccg_index_bng(x, y) >= 0) & (net.distance_to_network_m(lat, lon) <= _MAX_SNAP_M)
        lat_out, lon_out = np.concatenate([lat_out, lat[ok]]), np.concatenate([lon_out, lon[ok]])
    return lat_out[:n], lon_out[:n]


def _daily_counts(config: SynthConfig, days: list[date], rng: np.random.Generator) -> npt.NDArray[np.int64]:
    d = config.demand
    mean = np.array(
        [
            d.incidents_per_day
            * d.factor
            * d.month_factor[x.month - 1]
            * d.weekday_factor[x.weekday()]
            * _surge_mean(config, x)
            for x in days
        ]
    )
    cv2 = d.overdispersion
    day_effect = rng.gamma(1 / cv2, cv2, len(days)) if cv2 > 0 else np.ones(len(days))
    return np.asarray(rng.poisson(mean * day_effect), dtype=np.int64)


def _surge(config: SynthConfig, day: date) -> npt.NDArray[np.float64]:
    """The day's demand multiplier by London hour of day (1 but on the surge days)."""
    return np.asarray(config.demand.surge_days.get(f"{day:%m-%d}", (1.0,) * 24), dtype=float)


def _hour_share(config: SynthConfig, day: date) -> npt.NDArray[np.float64]:
    d = config.demand
    return np.asarray(d.hour_share_weekend if day.weekday() >= 5 else d.hour_share_weekday)


def _surge_mean(config: SynthConfig, day: date) -> float:
    """How many times an ordinary day's calls a surge day has."""
    share = _hour_share(config, day)
    return float((share * _surge(config, day)).sum() / share.sum())


def _call_times(
    config: SynthConfig, days: list[date], counts: npt.NDArray[np.int64], rng: np.random.Generator
) -> pd.Series:
    """Call times: each London day's real hours (23, 24 or 25 when clocks change) weighted by their local hour."""
    out: list[npt.NDArray[np.int64]] = []
    for day, n in zip(days, counts, strict=True):
        share = _hour_share(config, day) * _surge(config, day)
        slots = pd.date_range(
            pd.Timestamp(day, tz=LONDON_TZ),
            pd.Timestamp(day + timedelta(days=1), tz=LONDON_TZ),
            freq="h",
            inclusive="left",
        )
        weight = share[slots.hour]
        pick = rng.choice(len(slots), size=int(n), p=weight / weight.sum())
        start_s = slots.tz_convert("UTC").as_unit("s").asi8
        out.append(np.sort(start_s[pick] + rng.integers(0, 3600, int(n))))
    seconds = np.concatenate(out) if out else np.array([], dtype=np.int64)
    return pd.Series(pd.to_datetime(seconds, unit="s", utc=True))


def _choose(keys: list[str], probs: list[float], n: int, rng: np.random.Generator) -> npt.NDArray[np.str_]:
    p = np.asarray(probs, dtype=float)
    return np.asarray(keys)[rng.choice(len(keys), size=n, p=p / p.sum())]


def _lognormal(
    rng: np.random.Generator, median: npt.ArrayLike, sigma: npt.ArrayLike, n: int
) -> npt.NDArray[np.float64]:
    draws: npt.NDArray[np.float64] = np.asarray(median, dtype=float) * np.exp(
        np.asarray(sigma) * rng.standard_normal(n)
    )
    return draws


def streams_of(seed: int) -> dict[str, np.random.Generator]:
    """The named random streams (:data:`STREAMS`) of a generation run with ``seed``."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {name: np.random.default_rng(s) for name, s in zip(STREAMS, children, strict=True)}


def category_a_by_day(config: SynthConfig, start: date, n_days: int, seed: int) -> npt.NDArray[np.int64]:
    """The Category A calls :func:`make_calls` makes on each of ``n_days`` from ``start``, without making them.

    The same draws with ``seed`` in the same order (day counts, then categories, calls in day order: neither
    depends on where calls are), so the counts are exact: the demo week is chosen by them
    (:mod:`core.simulation.synth.demo_week`), never by its waits.
    """
    streams = streams_of(seed)
    days = [start + timedelta(days=i) for i in range(n_days)]
    counts = _daily_counts(config, days, streams["daily"])
    cats = _choose(
        list(config.category_share),
        list(config.category_share.values()),
        int(counts.sum()),
        streams["category"],
    )
    day = np.repeat(np.arange(n_days), counts)
    return np.bincount(day[np.isin(cats, ["red1", "red2"])], minlength=n_days).astype(np.int64)


def make_calls(
    config: SynthConfig,
    geo: Geography,
    net: RoadNetwork,
    start: date,
    n_days: int,
    streams: dict[str, np.random.Generator],
) -> pd.DataFrame:
    """Every call of ``n_days`` from ``start``: the incidents table's columns and the simulation's per-call draws.

    Columns: :data:`INCIDENT_COLUMNS` (the incidents table) and ``ready_s, urgent, want_fru, n_aeu, scene_aeu_s,
    scene_fru_s, convey, handover_s, second_hospital`` (for :class:`core.simulation.model.Calls`), sorted by call
    time.
    """
    days = [start + timedelta(days=i) for i in range(n_days)]
    counts = _daily_counts(config, days, streams["daily"])
    call_time = _call_times(config, days, counts, streams["times"])
    n = len(call_time)
    lat, lon = demand_points(n, config, geo, net, streams["where"])
    cats = _choose(list(config.category_share), list(config.category_share.values()), n, streams["category"])
    jc = config.job_cycle
    complaint = np.empty(n, dtype=object)
    want_fru = np.zeros(n, dtype=bool)
    n_aeu = np.zeros(n, dtype=np.int64)
    for cat in config.category_share:
        rows = np.flatnonzero(cats == cat)
        group = cat if cat in config.chief_complaints else "green"
        mix = config.chief_complaints[group]
        complaint[rows] = _choose(list(mix), list(mix.values()), len(rows), streams["complaint"])
        plan = config.plans[cat]
        chosen = _choose(list(plan), list(plan.values()), len(rows), streams["plan"])
        want_fru[rows] = [PLANS[p][0] for p in chosen]
        n_aeu[rows] = [PLANS[p][1] for p in chosen]
    handling_median = np.array([jc["call_handling_median_s"][c] for c in cats])
    handling_sigma = np.array([jc["call_handling_sigma"][c] for c in cats])
    convey_p = np.array([jc["convey_probability"][c] for c in cats])
    ccg_idx = geo.ccg_index(lat, lon)
    ids = [f"I{t:%Y%m%d}-{k:05d}" for k, t in _per_day_index(call_time)]
    determined = _lognormal(
        streams["determined"], jc["category_determined_median_s"], jc["category_determined_sigma"], n
    )
    complaint_s = np.minimum(
        _lognormal(streams["complaint_time"], jc["chief_complaint_median_s"], jc["chief_complaint_sigma"], n),
        determined,
    )  # the complaint is identified before (at the latest with) the disposition
    return pd.DataFrame(
        {
            "incident_id": ids,
            "call_time": call_time.to_numpy(),
            "lat": np.round(lat, 6),
            "lon": np.round(lon, 6),
            "category": cats,
            "chief_complaint": complaint,
            "ccg": [geo.ccg_codes[i] for i in ccg_idx],
            "category_time": (call_time + pd.to_timedelta(np.round(determined), unit="s")).to_numpy(),
            "chief_complaint_time": (call_time + pd.to_timedelta(np.round(complaint_s), unit="s")).to_numpy(),
            "ccg_idx": ccg_idx,
            "ready_s": _lognormal(streams["handling"], handling_median, handling_sigma, n),
            "urgent": np.isin(cats, sorted(config.urgent)),
            "want_fru": want_fru,
            "n_aeu": n_aeu,
            "scene_aeu_s": _lognormal(streams["scene"], jc["scene_aeu_median_s"], jc["scene_sigma"], n),
            "scene_fru_s": _lognormal(streams["scene"], jc["scene_fru_median_s"], jc["scene_sigma"], n),
            "convey": streams["convey"].random(n) < convey_p,
            "handover_s": _lognormal(streams["handover"], jc["handover_median_s"], jc["handover_sigma"], n)
            + _delays(streams["handover_delay"], jc["handover_delay_share"], jc["handover_delay_mean_s"], n),
            "second_hospital": streams["hospital"].random(n) < jc["second_hospital_probability"],
        }
    )


def _delays(rng: np.random.Generator, share: float, mean_s: float, n: int) -> npt.NDArray[np.float64]:
    """The long tail of handovers: with probability ``share`` an exponential delay of mean ``mean_s``, else 0."""
    delayed = rng.random(n) < share
    return np.where(delayed, rng.exponential(max(mean_s, 1e-9), n), 0.0)


def _per_day_index(call_time: pd.Series) -> list[tuple[int, pd.Timestamp]]:
    """(running number within its London day, local time) of each call, for readable incident ids."""
    local = call_time.dt.tz_convert(LONDON_TZ)
    day = local.dt.date.to_numpy()
    out: list[tuple[int, pd.Timestamp]] = []
    k, prev = 0, None
    for d, t in zip(day, local, strict=True):
        k = k + 1 if d == prev else 1
        prev = d
        out.append((k, t))
    return out
