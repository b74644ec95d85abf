"""Live mode under faults, with every part real: a redis-server, ``bluelight worker`` and ``bluelight serve``
processes, and the feed over HTTP. A worker SIGKILLed or the web process restarted during a feed loses no call and
evaluates none twice."""

from __future__ import annotations

import signal
import threading
import time

import pytest
from redis import Redis
from rq import Worker
from rq.registry import StartedJobRegistry

from bluelight.feed import FeedReport, Message, play, timeline
from core.records.incidents import Dataset
from tests.conftest import demo_day
from workers import live
from workers.embedded import free_port, private_redis, spawn_workers, web_process
from workers.queue import connect

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)

TOKEN = "fault-test-token"
ENV = {"BLUELIGHT_API_TOKEN": TOKEN}


@pytest.fixture(scope="module")
def messages(demo: Dataset) -> list[Message]:
    found = timeline(demo, demo_day(1), start_hour=8, hours=0.5)
    assert sum(m.incident_id is not None for m in found) >= 50
    return found


def workers_up(conn: Redis, n: int) -> None:
    deadline = time.monotonic() + 90
    while Worker.count(connection=conn) < n:
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.1)


def feed_in_thread(
    messages: list[Message], port: int, sent: list[int]
) -> tuple[threading.Thread, list[FeedReport]]:
    out: list[FeedReport] = []

    def run() -> None:
        out.append(
            play(
                messages,
                url=f"http://127.0.0.1:{port}",
                token=TOKEN,
                speed=150,
                wait_s=150,
                on_sent=lambda n: sent.append(n),
            )
        )

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, out


def each_call_once(conn: Redis, report: FeedReport, messages: list[Message]) -> None:
    calls = [m.incident_id for m in messages if m.incident_id is not None]
    assert not report.unanswered and not report.refused, (report.unanswered, report.refused)
    assert sorted(report.latency_s) == sorted(calls)
    arrived = live.arrivals(conn, 10_000)
    assert sorted(arrived) == sorted(calls), "every call stored once"
    evaluations = {k.decode(): int(v) for k, v in conn.hgetall("bluelight:live:evaluations").items()}
    assert evaluations == dict.fromkeys(calls, 1), "every call evaluated once"


def test_a_worker_killed_during_a_feed_loses_no_call_and_evaluates_none_twice(
    messages: list[Message],
) -> None:
    with private_redis() as url:
        conn, port, sent = connect(url), free_port(), []
        with web_process(url, port, env=ENV):
            with spawn_workers(url, 1) as first:
                workers_up(conn, 1)
                thread, report = feed_in_thread(messages, port, sent)
                started = StartedJobRegistry("dispatch", connection=conn)  # type: ignore[no-untyped-call]
                while len(sent) < len(messages) // 3 or not started.get_job_ids():
                    time.sleep(0.002)
                first[0].send_signal(signal.SIGKILL)  # in the middle of a job
                first[0].wait()
            killed_at = len(sent)
            with spawn_workers(url, 1):  # a replacement, as a supervisor would start
                thread.join(timeout=240)
        assert report, "the feed did not finish"
        assert 0 < killed_at < len(messages)
        each_call_once(conn, report[0], messages)


def test_the_web_process_restarted_during_a_feed_loses_no_call(messages: list[Message]) -> None:
    with private_redis() as url:
        conn, port, sent = connect(url), free_port(), []
        with spawn_workers(url, 1):
            workers_up(conn, 1)
            with web_process(url, port, env=ENV) as first:
                thread, report = feed_in_thread(messages, port, sent)
                while len(sent) < len(messages) // 3:
                    time.sleep(0.01)
                first.send_signal(signal.SIGKILL)
                first.wait()
            restarted_at = len(sent)
            with web_process(url, port, env=ENV):
                thread.join(timeout=240)
        assert report, "the feed did not finish"
        assert 0 < restarted_at < len(messages) and report[0].retries > 0, "the feed saw the web process go"
        each_call_once(conn, report[0], messages)
