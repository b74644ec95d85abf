"""Dash's callback endpoint answers malformed requests with 4xx, never 500 (a real Flask test client, real Redis)."""

from __future__ import annotations

from dash import Dash
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dashboard.guard import UPDATE_PATH, callback_problem
from tests.dashboard.conftest import callback_request

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def test_the_bare_malformed_requests_are_400_with_the_field(app: Dash) -> None:
    client = app.server.test_client()
    key, cb = next(
        (k, cb) for k, cb in app.callback_map.items() if "callback" in cb and isinstance(cb["output"], list)
    )
    multi = callback_request(key, cb, [None] * (len(cb["inputs"]) + len(cb.get("state", []))))
    assert (
        client.post(UPDATE_PATH, json=multi).status_code < 400
    )  # the well-formed request itself is answered
    for body, field in (
        ({}, "output"),
        ([], "body"),
        ({"output": "no-such.children"}, "output"),
        ({"output": next(iter(app.callback_map)), "inputs": "x"}, "inputs"),
        ({k: v for k, v in multi.items() if k != "outputs"}, "outputs"),  # Dash's own fallback broke on this
        ({**multi, "outputs": [{**o, "id": "no-such"} for o in multi["outputs"]]}, "outputs"),
    ):
        answer = client.post(UPDATE_PATH, json=body)
        assert answer.status_code == 400 and answer.get_json()["field"] == field, (body, answer.data)
    assert client.post(UPDATE_PATH, data="not json", content_type="application/json").status_code == 400


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_request_to_the_callback_endpoint_is_never_a_server_error(app: Dash, data: st.DataObject) -> None:
    """Random bodies, and real callbacks given random values: a refusal (4xx) or an answer, never a 500."""
    client = app.server.test_client()
    key = data.draw(st.sampled_from(sorted(app.callback_map)))
    cb = app.callback_map[key]
    n = len(cb["inputs"]) + len(cb.get("state", []))
    well_formed = callback_request(key, cb, data.draw(st.lists(JSON, min_size=n, max_size=n)))
    some_fields = st.fixed_dictionaries({}, optional={k: st.just(v) | JSON for k, v in well_formed.items()})
    body = data.draw(st.one_of(st.just(well_formed), JSON, some_fields))
    answer = client.post(UPDATE_PATH, json=body)
    assert answer.status_code < 500, (key, body, answer.data[:300])
    if callback_problem(body, app.callback_map) is not None:
        assert answer.status_code == 400
