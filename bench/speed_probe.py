"""How fast this machine runs right now, for the benchmarks to print beside their seconds.

The same code on the same data has taken from 1x to 3x as long on this machine from one hour or day to the next
(CHANGELOG.md keeps the measurements): it is a virtual machine, and its hypervisor at times gives a third of its
CPU time to
others (*steal*, counted by the kernel in ``/proc/stat``). So a benchmark's seconds mean little without the
machine's speed beside them. Two measures:

- :func:`probe_s`, one fixed piece of Bluelight's own kind of work, timed: many-to-one sweeps of the bundled
  network from fixed random vehicles, and pandas factorising a million fixed strings (the start-up's kind). Its
  best of three runs is reported: slower runs are the machine being slow, never the probe doing more.
- :class:`Steal`, the share of the CPU time this machine's processes wanted while a stage ran that the hypervisor
  gave to others (stolen over stolen and used: an idle core steals nothing).
- :func:`two_cores`, how much more work the machine's two cores do at once than one: the ceiling of any speed-up
  from two workers at the hour it is measured. It gave 1.14x to 1.98x here on 2026-12-25, changing within minutes
  and with no steal counted: the second core is a share of the host's, not always a whole one.

    python bench/speed_probe.py
"""

from __future__ import annotations

import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.synchronize import Barrier
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the probe's own modules are imported where it runs: a benchmark that imports this module
    # times its stages from their own imports on (bench_chain's one process), which must not find them loaded
    from core.routing.engine import RoutingEngine

__all__ = ["Steal", "probe_s", "two_cores"]

SWEEPS = 4_000
"""Times 51 random nodes are put on the road and 50 of them routed to the other in one sweep (about 1.3 s in all)."""
STRINGS = 1_000_000
"""Fixed random incident ids made and factorised (about 0.9 s)."""


def _work(engine: RoutingEngine, rng_seed: int = 0) -> float:
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(rng_seed)
    net, router = engine.net, engine.router("blue-light")
    nodes = rng.integers(0, len(net.node_lat), size=(SWEEPS, 51))
    started = time.perf_counter()
    for row in nodes:
        points = net.on_road(net.node_lat[row], net.node_lon[row])
        router.many_to_one(points[:-1], points[-1:], depart=int(row[0] % 168))
    ids = pd.Series([f"INC-{k:07d}" for k in rng.integers(0, 10**7, size=STRINGS)])
    pd.factorize(ids.to_numpy(object))
    return time.perf_counter() - started


class Steal:
    """The share of wanted CPU time (used or stolen, every core's) stolen since it was made, when :meth:`share` asks."""

    def __init__(self) -> None:
        self._at = _cpu_jiffies()

    def share(self) -> float:
        """Stolen over stolen and used jiffies since this was made (NaN where the kernel does not say)."""
        now = _cpu_jiffies()
        if now is None or self._at is None:
            return float("nan")
        steal, used = (b - a for a, b in zip(self._at, now, strict=True))
        return steal / (steal + used) if steal + used else float("nan")


def _cpu_jiffies() -> tuple[int, int] | None:
    """(stolen, used) jiffies of every core since boot, from ``/proc/stat``'s ``cpu`` line; None off Linux."""
    try:
        with open("/proc/stat") as fh:
            fields = [int(v) for v in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice, already counted in user and nice]
    if len(fields) < 8:
        return None
    return fields[7], sum(fields[:3]) + fields[5] + fields[6]


def probe_s(engine: RoutingEngine | None = None) -> float:
    """Seconds the fixed work takes here now: the best of three runs (lower is a faster machine)."""
    from core.io import open_engine

    engine = engine or open_engine()
    return min(_work(engine) for _ in range(3))


def two_cores(engine: RoutingEngine | None = None) -> float:
    """The work two processes do at once over one's, now: 2 x one probe's time / two probes' at once (2.0: two
    whole cores). Each its best of three rounds; a round at once ends when the slower of the two ends."""
    alone, spawn = probe_s(engine), mp.get_context("spawn")
    barrier = spawn.Barrier(2)
    with ProcessPoolExecutor(2, mp_context=spawn, initializer=_ready, initargs=(barrier,)) as pool:
        together = min(max(pool.map(_at_once, range(2))) for _ in range(3))
    return 2 * alone / together


_BARRIER: Barrier | None = None
"""In a process of :func:`two_cores`: where its round waits for the other process's."""


def _ready(barrier: Barrier) -> None:
    global _BARRIER
    _BARRIER = barrier


def _at_once(_: int) -> float:
    """One run of the fixed work, started when the other process's starts (each task waits at the barrier, so the
    two of a round run in the two processes)."""
    from core.io import open_engine

    engine = open_engine()
    assert _BARRIER is not None
    _BARRIER.wait()
    return _work(engine)


if __name__ == "__main__":
    steal = Steal()
    seconds = probe_s()
    print(
        f"speed probe: {seconds:.2f} s (the best of three runs of the same fixed work; lower is faster); "
        f"the hypervisor took {steal.share():.0%} of the CPU time it wanted meanwhile; "
        f"two at once did {two_cores():.2f}x the work of one"
    )
