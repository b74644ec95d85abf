from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.clock import hour_of_week
from core.errors import ConfigError
from core.io import bundled_profile_path, read_profile
from core.io.profiles import write_profile
from core.routing.network import ROAD_CLASSES, RoadNetwork
from core.routing.profiles import TIME_BANDS, NetworkProfile, StraightLineProfile


def test_bundled_profiles_load_with_their_sources() -> None:
    blue, civ, line = (read_profile(n) for n in ("blue-light", "civilian", "straight-line"))
    assert isinstance(blue, NetworkProfile) and isinstance(civ, NetworkProfile)
    assert isinstance(line, StraightLineProfile)
    assert all(p.sources for p in (blue, civ, line))
    assert civ.hour_factor.shape == (4, 168)
    # weekday hours share bands across days: 8 bands for the week, not 168
    assert len(np.unique(civ.band_of_hour)) == 8
    assert civ.band_of_hour[8] == civ.band_of_hour[24 + 8] != civ.band_of_hour[5 * 24 + 8]


def test_literature_blue_light_gains_most_in_rush_hour() -> None:
    blue, civ = read_profile("blue-light-literature"), read_profile("civilian")
    assert isinstance(blue, NetworkProfile) and isinstance(civ, NetworkProfile)
    a_road = 1
    ratio = (blue.speed_fraction_of_limit[a_road] * blue.hour_factor[a_road]) / (
        civ.speed_fraction_of_limit[a_road] * civ.hour_factor[a_road]
    )
    assert ratio[8] > ratio[13] > ratio[3] > 1  # peak > off-peak > night > no gain


def test_the_bundled_blue_light_profile_is_the_one_fitted_to_lfb_journeys() -> None:
    doc = json.loads(bundled_profile_path("blue-light").read_text())
    blue = read_profile("blue-light")
    assert isinstance(blue, NetworkProfile) and blue.speed_kph is not None and blue.limit_factor is None
    provenance = doc["provenance"]
    assert "London Fire Brigade" in provenance["data"] and provenance["journeys"] == 6708
    assert blue.fitted_to == provenance["journeys_fingerprint"]
    cv = provenance["cross_validated"]
    assert cv["blue-light (fitted)"]["mae_s"] < cv["blue-light-literature"]["mae_s"]
    assert len(np.unique(blue.band_of_hour)) == len(TIME_BANDS)  # one prepared metric per time band


def test_speed_kph_junction_delay_and_no_cap(london: RoadNetwork, tmp_path: Path) -> None:
    base = json.loads(bundled_profile_path("civilian").read_text())
    del base["speed_fraction_of_limit"]
    doc = {
        **base,
        "speed_kph": {"motorway": 90, "a_road": 60, "b_road": 50, "minor": 40},
        "limit_factor": None,
    }
    (tmp_path / "p.json").write_text(
        json.dumps({**doc, "hour_of_week_factor": {c: [[1.0] * 24] * 7 for c in ROAD_CLASSES}})
    )
    flat = read_profile(tmp_path / "p.json")
    (tmp_path / "j.json").write_text(
        json.dumps({**json.loads((tmp_path / "p.json").read_text()), "junction_delay_s": 3})
    )
    slowed = read_profile(tmp_path / "j.json")
    assert isinstance(flat, NetworkProfile) and isinstance(slowed, NetworkProfile)
    speed = flat.arc_speed_kph(london, 8)
    np.testing.assert_allclose(
        speed, np.array([90, 60, 50, 40.0])[london.arc_class]
    )  # the limit plays no part
    extra = slowed.arc_travel_time_s(london, 8) - flat.arc_travel_time_s(london, 8)
    np.testing.assert_allclose(extra, 3.0 * london.node_is_junction[london.arc_head])
    assert 0.5 < london.node_is_junction.mean() < 0.95


def test_written_profiles_read_back_the_same(tmp_path: Path) -> None:
    for name in ("blue-light", "blue-light-literature", "civilian"):
        prof = read_profile(name)
        assert isinstance(prof, NetworkProfile)
        write_profile(prof, tmp_path / f"{name}.json", provenance={"note": "test"})
        back = read_profile(tmp_path / f"{name}.json")
        assert isinstance(back, NetworkProfile)
        for field in ("speed_kph", "speed_fraction_of_limit"):
            a, b = getattr(prof, field), getattr(back, field)
            assert (a is None and b is None) or np.allclose(a, b, rtol=1e-4)
        np.testing.assert_allclose(back.hour_factor, prof.hour_factor, rtol=1e-3)
        assert (back.limit_factor, back.junction_delay_s) == (
            prof.limit_factor,
            pytest.approx(prof.junction_delay_s),
        )


def test_hour_of_week() -> None:
    from datetime import datetime

    assert hour_of_week(datetime(2016, 1, 4, 0, 0)) == 0  # Monday
    assert hour_of_week(datetime(2016, 1, 10, 23, 59)) == 167  # Sunday
    assert hour_of_week(5) == 5
    with pytest.raises(ValueError, match="outside 0-167"):
        hour_of_week(-1)


def _profile(tmp_path: Path, **changes: object) -> Path:
    doc = json.loads(bundled_profile_path("civilian").read_text())
    doc.update(changes)
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"kind": "teleport"}, r"mine.json, field 'kind': 'teleport' is not"),
        ({"limit_factor": -1}, r"mine.json, field 'limit_factor': -1 is not a positive number"),
        ({"limit_factor": float("nan")}, r"mine.json, field 'limit_factor': nan is not a positive number"),
        ({"offroad_speed_kph": 1e309}, r"mine.json, field 'offroad_speed_kph': inf is not a positive number"),
        ({"junction_delay_s": "slow"}, r"mine.json, field 'junction_delay_s': 'slow' is not a number"),
        (
            {"speed_kph": {"a_road": 50}},
            r"mine.json: give exactly one of 'speed_fraction_of_limit' and 'speed_kph'",
        ),
        (
            {"speed_fraction_of_limit": {"motorway": 1, "a_road": "fast", "b_road": 1, "minor": 1}},
            r"field 'speed_fraction_of_limit': every value must be a positive number",
        ),
        (
            {"speed_fraction_of_limit": {"a_road": 0.5}},
            r"field 'speed_fraction_of_limit': needs exactly the road",
        ),
        (
            {"hour_of_week_factor": {"motorway": [[1.0] * 24] * 6, "a_road": [], "b_road": [], "minor": []}},
            r"field 'hour_of_week_factor.motorway': needs 7 rows of 24 positive numbers \(Monday first\), "
            r"got shape \(6, 24\)",
        ),
    ],
)
def test_bad_profiles_name_file_and_field(tmp_path: Path, changes: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        read_profile(_profile(tmp_path, **changes))


def test_a_service_can_calibrate_its_own(tmp_path: Path) -> None:
    slow = _profile(
        tmp_path,
        name="slow",
        speed_fraction_of_limit={c: 0.25 for c in ("motorway", "a_road", "b_road", "minor")},
    )
    prof = read_profile(slow)
    assert isinstance(prof, NetworkProfile) and prof.name == "slow"
    with pytest.raises(ConfigError, match="no such profile"):
        read_profile(tmp_path / "missing.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"list\.json: a profile is a JSON object, not list"):
        read_profile(tmp_path / "list.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ConfigError, match=r"broken\.json: not valid JSON"):
        read_profile(tmp_path / "broken.json")


_VALUE = st.recursive(
    st.none()
    | st.booleans()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(-5, 5)
    | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.sampled_from([*ROAD_CLASSES, "x"]), inner, max_size=5)
    ),
    max_leaves=8,
)
_FIELDS = [
    "kind",
    "name",
    "limit_factor",
    "offroad_speed_kph",
    "junction_delay_s",
    "speed_kph",
    "speed_fraction_of_limit",
    "hour_of_week_factor",
    "description",
]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    changes=st.dictionaries(st.sampled_from(_FIELDS), _VALUE, max_size=4),
    drop=st.sets(st.sampled_from(_FIELDS)),
)
def test_any_profile_file_gives_a_profile_or_a_config_error(
    tmp_path: Path, changes: dict[str, object], drop: set[str]
) -> None:
    doc = json.loads(bundled_profile_path("civilian").read_text())
    doc.update(changes)
    for field in drop:
        doc.pop(field, None)
    path = tmp_path / "any.json"
    path.write_text(json.dumps(doc))
    try:
        profile = read_profile(path)
    except ConfigError as err:
        assert "any.json" in str(err)
        return
    assert isinstance(profile, NetworkProfile | StraightLineProfile)
