"""The replay's closed-loop world: simulate it in a worker when chosen, and say when the map can draw it.

The world is the whole data set's span dispatched by a configuration (:mod:`core.closed_loop.replay_world`), so choosing
another day replays the same world; choosing the record again draws the record's fleet. The replay's own callbacks
(:mod:`dashboard.callbacks.replay`) draw the world's fleet and review cards once
:data:`dashboard.ids.WORLD_READY` names it.
"""

from __future__ import annotations

from typing import Any

from dash import Input, Output, State, no_update
from redis.exceptions import RedisError

from core.errors import BluelightError
from dashboard import ids
from dashboard.layout.replay import WORLDS
from dashboard.registry import callback
from dashboard.services import services, user_message

__all__ = ["READY", "SIMULATING", "choose_world", "poll_world"]

SIMULATING = (
    "Simulating the closed-loop world ({config}, SYNTHETIC) in a worker: the data set's days, dispatched by it. "
    "A week takes from half a minute to two minutes; the map draws the record's fleet until then."
)
READY = (
    "The map draws the closed-loop world's fleet ({config}, SYNTHETIC: idle vehicles where the simulation had "
    "them); each call's review says which vehicles it sent, beside the record."
)


def _world_run_id(raw: object) -> str | None:
    """The world run the page holds, if well formed (the browser may send anything back)."""
    if isinstance(raw, dict) and isinstance(raw.get("run_id"), str) and isinstance(raw.get("config"), str):
        return str(raw["run_id"])
    return None


@callback(
    Output(ids.WORLD_RUN, "data"),
    Output(ids.WORLD_READY, "data"),
    Output(ids.WORLD_TEXT, "children"),
    Input(ids.WORLD, "value"),
)
def choose_world(config: Any) -> tuple[Any, Any, str]:
    """Enqueue the chosen world (idempotent: the same choice is the same run), or go back to the record."""
    if not config:
        return None, None, ""
    s = services()
    if not isinstance(config, str) or config not in WORLDS:
        why = f"{config!r} is not one of the closed-loop worlds offered: choose one from the list."
    elif not s.ds.meta.synthetic:
        why = f"{s.ds.meta.label} is not synthetic: a closed-loop world is simulated from synthetic data."
    else:
        try:
            run = s.submit_world(config)
        except (BluelightError, RedisError) as err:
            why = user_message(err, s.redis_url)
        else:
            return {"run_id": run.run_id, "config": config}, None, SIMULATING.format(config=config)
    return None, None, why


@callback(
    Output(ids.WORLD_READY, "data", allow_duplicate=True),
    Output(ids.WORLD_TEXT, "children", allow_duplicate=True),
    Input(ids.POLL, "n_intervals"),
    State(ids.WORLD_RUN, "data"),
    State(ids.WORLD_READY, "data"),
    prevent_initial_call=True,
)
def poll_world(_n: int, world_run: Any, ready: Any) -> tuple[Any, Any]:
    """Once the world's job is done and read, its run id (once); a failure's reason as the text."""
    run_id = _world_run_id(world_run)
    if run_id is None or ready == run_id:
        return no_update, no_update
    s = services()
    try:
        progress = s.progress(run_id)
        if progress.failures:
            return None, "The closed-loop world failed: " + "; ".join(progress.failures.values())
        world = s.world(run_id) if progress.complete else None
    except (BluelightError, RedisError) as err:
        return no_update, user_message(err, s.redis_url)
    if world is None:
        return no_update, no_update
    return run_id, READY.format(config=world.config)
