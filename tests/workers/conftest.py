"""Worker tests talk to a real redis-server over TCP (their own, on a free port) and to real worker processes."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from redis import Redis

from core.records.incidents import Dataset
from workers.embedded import private_redis
from workers.queue import connect


@pytest.fixture(scope="module")
def redis_url() -> Iterator[str]:
    with private_redis() as url:
        yield url


@pytest.fixture
def conn(redis_url: str) -> Iterator[Redis]:
    c = connect(redis_url)
    c.flushdb()
    yield c
    c.flushdb()


@pytest.fixture(scope="session")
def fingerprint(demo: Dataset) -> str:
    return demo.fingerprint()
