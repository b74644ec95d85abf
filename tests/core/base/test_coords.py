"""Coordinates: the transforms agree both ways, from any thread, and in a forked child; repeats computed once."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.coords import DISTINCT_FROM, on_distinct_points, to_bng, to_wgs84


def test_round_trip_from_other_threads_and_a_forked_child() -> None:
    lat, lon = np.array([51.5007, 51.3, 51.69]), np.array([-0.1246, 0.1, -0.5])
    x, y = to_bng(lat, lon)
    found: list[tuple[np.ndarray, np.ndarray]] = []
    threads = [threading.Thread(target=lambda: found.append(to_wgs84(x, y))) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert len(found) == 4
    for back_lat, back_lon in found:
        assert np.allclose(back_lat, lat, atol=1e-7) and np.allclose(back_lon, lon, atol=1e-7)
    pid = os.fork()
    if pid == 0:  # the child: its transforms must not wait for the parent's thread, which it does not have
        ok = np.allclose(to_bng(lat, lon)[0], x)
        os._exit(0 if ok else 1)
    deadline = time.monotonic() + 30
    while (done := os.waitpid(pid, os.WNOHANG))[0] == 0:
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise AssertionError("the forked child's transform hung")
        time.sleep(0.05)
    assert os.waitstatus_to_exitcode(done[1]) == 0


@settings(max_examples=40, deadline=None)
@given(
    places=st.lists(
        st.tuples(
            st.floats(51.2, 51.8) | st.just(float("nan")), st.floats(-0.6, 0.4) | st.just(float("nan"))
        ),
        min_size=1,
        max_size=300,
    ),
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([5, DISTINCT_FROM - 1, DISTINCT_FROM, 3 * DISTINCT_FROM]),
)
def test_a_function_on_distinct_points_is_the_function_on_every_point(
    places: list[tuple[float, float]], seed: int, n: int
) -> None:
    """Repeated points (and points with a NaN coordinate, which may share one answer) give what each alone gives."""
    pick = np.random.default_rng(seed).integers(0, len(places), n)
    lat, lon = np.array(places)[pick].T

    def fn(la: np.ndarray, lo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        missing = np.isnan(la) | np.isnan(lo)
        return np.where(missing, np.inf, la * 3.0 - lo), np.where(missing, -1, np.floor(la * 1e4)).astype(
            np.int64
        )

    got, want = on_distinct_points(fn, lat, lon), fn(lat, lon)
    assert [g.dtype for g in got] == [w.dtype for w in want]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
