"""Process hygiene: what we start stops on one SIGTERM, even while Redis is away."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from workers.embedded import free_port


def test_a_worker_waiting_for_redis_says_so_and_stops_on_one_sigterm() -> None:
    url = f"redis://127.0.0.1:{free_port()}/0"  # nothing listens there
    proc = subprocess.Popen([sys.executable, "-m", "bluelight", "worker", "--url", url], stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        assert proc.stderr is not None
        deadline, seen = time.monotonic() + 90, ""
        while "waiting for Redis" not in seen:  # after loading its data set (a few seconds)
            assert time.monotonic() < deadline, seen
            line = proc.stderr.readline()
            assert line or proc.poll() is None, seen
            seen += line
        assert url in seen and "retrying" in seen
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
