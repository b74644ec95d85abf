from __future__ import annotations

import pandas as pd

from core.records.categories import (
    ARP_FROM_PRE2017,
    CATEGORY_A,
    PRE2017_FROM_ARP,
    TARGET_S,
    Category,
    clock_start,
)


def _t(*times: str) -> pd.Series:
    return pd.Series(pd.to_datetime(list(times), utc=True, format="ISO8601"))


def test_clock_start_rule() -> None:
    cat = pd.Series(["red1", "green1", "green2", "green3", "C1", "C2"])
    call = _t(*["2016-01-04 08:00:00"] * 6)
    dispatch = _t(
        "2016-01-04 08:01",
        "2016-01-04 08:01",
        "2016-01-04 08:10",
        "2016-01-04 08:10",
        "2016-01-04 08:02",
        "2016-01-04 08:03",
    )
    determined = _t(
        "2016-01-04 08:00:30",
        "2016-01-04 08:02",
        "2016-01-04 08:02",
        "2016-01-04 08:09",
        "2016-01-04 08:00:30",
        "2016-01-04 08:00:40",
    )
    got = clock_start(cat, call, dispatch, determined).dt.strftime("%H:%M:%S").tolist()
    # red1 and C1 from answer; others: earliest of first dispatch, category determined, answer + 240 s
    assert got == ["08:00:00", "08:01:00", "08:02:00", "08:04:00", "08:00:00", "08:00:40"]


def test_clock_start_with_unknown_times_falls_back_to_240_s() -> None:
    got = clock_start(
        pd.Series(["green4"]),
        _t("2016-01-04 08:00"),
        pd.Series([pd.NaT], dtype="datetime64[ns, UTC]"),
        pd.Series([pd.NaT], dtype="datetime64[ns, UTC]"),
    )
    assert got.dt.strftime("%H:%M:%S").tolist() == ["08:04:00"]


def test_schemes_targets_and_mapping() -> None:
    assert {Category.RED1, Category.RED2} == CATEGORY_A
    assert TARGET_S[Category.RED1] == TARGET_S[Category.RED2] == 480
    assert TARGET_S[Category.GREEN1] == 1200 and TARGET_S[Category.GREEN4] == 4 * 3600
    pre = {c for c in Category if not c.value.startswith("C")}
    assert set(ARP_FROM_PRE2017) == pre and set(PRE2017_FROM_ARP) == set(Category) - pre
    # the mapping back lands in a category that maps forward to where it came from
    assert all(ARP_FROM_PRE2017[PRE2017_FROM_ARP[c]] == c for c in PRE2017_FROM_ARP)
