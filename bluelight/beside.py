"""Work beside a command, in a process of its own on another core (``generate`` makes the control worlds so).

The process is spawned (a fresh interpreter: it shares nothing of the command's state, only the arguments it is
given), asks for SIGTERM when the command's process dies (:func:`workers.embedded.die_with_parent`), and is stopped
when the command leaves the ``with`` block another way than by :meth:`Beside.wait` (an error, Ctrl-C). A failure
there is the helper's own: it prints one line on stderr and never fails the command.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from workers.embedded import die_with_parent

__all__ = ["Beside", "beside", "free_memory_mb", "spare_core"]


def spare_core() -> bool:
    """Whether this process may use two cores (else work beside it would only slow it down)."""
    return (
        len(os.sched_getaffinity(0)) >= 2 if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1) >= 2
    )


def free_memory_mb() -> float | None:
    """Memory the system can give without swapping (Linux's MemAvailable), in MB; None where it does not say."""
    try:
        with open("/proc/meminfo") as meminfo:
            line = next(line for line in meminfo if line.startswith("MemAvailable:"))
    except (OSError, StopIteration):
        return None
    return int(line.split()[1]) / 1024


class Beside:
    """A process started by :func:`beside`."""

    def __init__(self, process: Any) -> None:
        self._process = process

    def wait(self) -> bool:
        """Until it ends; whether it did its work."""
        self._process.join()
        return bool(self._process.exitcode == 0)


@contextmanager
def beside(target: Callable[..., object], *args: Any) -> Iterator[Beside]:
    """Run ``target(*args)`` in a spawned process while the block runs; stopped if the block leaves unwaited."""
    process = mp.get_context("spawn").Process(
        target=_run, args=(die_with_parent(), target, args), name=getattr(target, "__name__", "beside")
    )
    process.start()
    try:
        yield Beside(process)
    finally:
        if process.is_alive():
            process.terminate()
            process.join(10)


def _run(arm: Callable[[], None] | None, target: Callable[..., object], args: tuple[Any, ...]) -> None:
    if arm is not None:
        arm()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the command too, which stops this process
    try:
        target(*args)
    except Exception as err:  # the command goes on without this work: say why, in one line
        print(
            f"bluelight: {getattr(target, '__name__', 'work beside')}: {type(err).__name__}: {err}",
            file=sys.stderr,
        )
        sys.exit(1)
