"""Coordinates: the transforms agree both ways, from any thread, and in a forked child."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np

from core.coords import to_bng, to_wgs84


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
