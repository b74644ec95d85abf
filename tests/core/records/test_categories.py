from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from core.bundled import bundled_path
from core.errors import ConfigError
from core.records.categories import (
    ARP_FROM_PRE2017,
    CATEGORY_A,
    PRE2017_FROM_ARP,
    TARGET_S,
    Category,
    clock_start,
    read_clock_rules,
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
    moments = {"call_time": call, "first_dispatch": dispatch, "category_time": determined}
    got = clock_start(cat, moments).dt.strftime("%H:%M:%S").tolist()
    # red1 and C1 from answer; others: earliest of first dispatch, category determined, answer + 240 s
    assert got == ["08:00:00", "08:01:00", "08:02:00", "08:04:00", "08:00:00", "08:00:40"]


def test_red2_starts_at_the_earliest_of_complaint_disposition_or_a_minute_after_connect() -> None:
    """Dispatch on Disposition (3 March 2017 answer): each of the three moments wins once."""
    call = _t(*["2016-01-04 08:00:00"] * 4)
    moments = {
        "call_time": call,
        "chief_complaint_time": _t("2016-01-04 08:00:20", "2016-01-04 08:00:50", "2016-01-04 08:02", "NaT"),
        "category_time": _t("2016-01-04 08:00:40", "2016-01-04 08:00:30", "2016-01-04 08:03", "NaT"),
        "first_dispatch": _t(*["2016-01-04 08:00:05"] * 4),  # not a Red 2 moment: never the start
    }
    got = clock_start(pd.Series(["red2"] * 4), moments).dt.strftime("%H:%M:%S").tolist()
    assert got == ["08:00:20", "08:00:30", "08:01:00", "08:01:00"]
    # without the optional columns at all, the rule still holds: a minute after connect at the latest
    only_call = clock_start(pd.Series(["red2", "red1"]), {"call_time": call[:2]})
    assert only_call.dt.strftime("%H:%M:%S").tolist() == ["08:01:00", "08:00:00"]


def test_clock_start_with_unknown_times_falls_back_to_240_s() -> None:
    nat = pd.Series([pd.NaT], dtype="datetime64[ns, UTC]")
    moments = {"call_time": _t("2016-01-04 08:00"), "first_dispatch": nat, "category_time": nat}
    got = clock_start(pd.Series(["green4"]), moments)
    assert got.dt.strftime("%H:%M:%S").tolist() == ["08:04:00"]


def test_the_rules_are_data_a_service_can_change(tmp_path: Path) -> None:
    doc = json.loads(bundled_path("clocks_2016.json").read_text())
    doc["categories"]["red2"]["earliest_of"] = [{"moment": "call_time"}]  # the pre-2016 rule
    path = tmp_path / "clocks.json"
    path.write_text(json.dumps(doc))
    rules = read_clock_rules(path)
    got = clock_start(pd.Series(["red2"]), {"call_time": _t("2016-01-04 08:00")}, rules)
    assert got.dt.strftime("%H:%M:%S").tolist() == ["08:00:00"]
    assert "Dispatch on Disposition" in read_clock_rules().source["red2"]


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (
            lambda d: d["categories"].update(red9=d["categories"]["red1"]),
            "categories.red9': unknown category",
        ),
        (
            lambda d: d["categories"]["red2"]["earliest_of"].append({"moment": "lunch"}),
            "categories.red2.earliest_of[3].moment': unknown moment 'lunch'",
        ),
        (
            lambda d: d["categories"]["red2"]["earliest_of"].append({"moment": "call_time", "after_s": -5}),
            "categories.red2.earliest_of[3].after_s': -5 is negative",
        ),
        (
            lambda d: d["categories"]["green1"].update(earliest_of=[]),
            "categories.green1.earliest_of': no moment",
        ),
        (lambda d: d["categories"].pop("C3"), "field 'categories': no clock rule for C3"),
        (lambda d: d["categories"]["red1"].pop("source"), "field 'categories.red1.source': missing"),
    ],
)
def test_a_bad_clock_rules_file_names_the_file_and_the_field(
    tmp_path: Path, change: Callable[[dict[str, Any]], None], words: str
) -> None:
    doc = json.loads(bundled_path("clocks_2016.json").read_text())
    change(doc)
    path = tmp_path / "my_clocks.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=r"my_clocks\.json") as err:
        read_clock_rules(path)
    assert words in str(err.value)


def test_schemes_targets_and_mapping() -> None:
    assert {Category.RED1, Category.RED2} == CATEGORY_A
    assert TARGET_S[Category.RED1] == TARGET_S[Category.RED2] == 480
    assert TARGET_S[Category.GREEN1] == 1200 and TARGET_S[Category.GREEN4] == 4 * 3600
    pre = {c for c in Category if not c.value.startswith("C")}
    assert set(ARP_FROM_PRE2017) == pre and set(PRE2017_FROM_ARP) == set(Category) - pre
    # the mapping back lands in a category that maps forward to where it came from
    assert all(ARP_FROM_PRE2017[PRE2017_FROM_ARP[c]] == c for c in PRE2017_FROM_ARP)
