"""The live API's rate limit is one limit for every web process of one Redis (two real ``bluelight serve``)."""

from __future__ import annotations

import pytest

from tests.conftest import api_status
from workers.embedded import free_port, private_redis, web_process

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)


def test_two_web_processes_share_one_limit() -> None:
    env = {"BLUELIGHT_API_TOKEN": "limit-test-token", "BLUELIGHT_API_RATE_LIMIT": "6/minute"}
    with private_redis() as url:
        ports = free_port(), free_port()
        with web_process(url, ports[0], env=env), web_process(url, ports[1], env=env):
            answers = [api_status(ports[k % 2], env["BLUELIGHT_API_TOKEN"]) for k in range(10)]
    # each process alone would take 6 a minute (12 between them); shared, the two take 6 in all (the health check
    # answers 503 here, with no worker running, but it is answered: only 429 is the limit)
    assert answers.count(429) == 4 and 429 not in answers[:6], answers
