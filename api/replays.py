"""The trace endpoint's two bounds: run ids indexed once per spec, replays queued up to a limit.

``RunIndex`` expands a job's spec once (``espp_traffic.batch.expand``) into
``run_id -> position in the expansion`` and keeps the indexes of the last
``max_specs`` specs by ``spec_hash``: a request for a run, known or not, is a
dictionary look-up after the first (at 100,000 runs the expansion takes seconds;
the index holds ids and integers only, about 10 MB, where the RunSpecs would take
over 100 MB). The replay itself, in a worker process, expands the spec again to
get its ``RunSpec`` (:func:`replay_run`): that costs the worker the same seconds,
bounded by the queue, and keeps the service's memory small.

``ReplayQueue`` admits at most ``limit`` replays running or waiting at once; one
more is refused (the route answers 429 with ``Retry-After``). Requests for the
same trace while it is being replayed share that one replay.
"""

from __future__ import annotations

import asyncio
import threading
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Any


class RunIndex:
    """``run_id -> position in expand(spec)`` per spec hash, the last ``max_specs``."""

    def __init__(self, max_specs: int = 4) -> None:
        self.max_specs = max_specs
        self._indexes: OrderedDict[str, dict[str, int]] = OrderedDict()
        self._lock = threading.Lock()

    def find(self, spec: dict[str, Any], spec_hash: str, run_id: str) -> int | None:
        """The run's position in the expansion, or ``None`` (blocking: call it in a
        thread)."""
        with self._lock:  # one expansion per spec, even for concurrent first requests
            index = self._indexes.get(spec_hash)
            if index is None:
                index = self._build(spec)
                self._indexes[spec_hash] = index
                while len(self._indexes) > self.max_specs:
                    self._indexes.popitem(last=False)
            self._indexes.move_to_end(spec_hash)
        return index.get(run_id)

    @staticmethod
    def _build(spec: dict[str, Any]) -> dict[str, int]:
        from espp_traffic.batch import expand
        from espp_traffic.batch.spec import parse_spec

        return {rs.run_id: k for k, (_, rs) in enumerate(expand(parse_spec(spec)))}


def replay_run(
    spec: dict[str, Any], position: int, run_id: str, run_fn: str | None, target: str
) -> str:
    """Worker-process entry: the run at ``position`` of ``expand(spec)`` replayed with its
    trace into ``target`` (:func:`api.results.replay_trace`); returns the path written."""
    from api.results import replay_trace
    from espp_traffic.batch import expand
    from espp_traffic.batch.spec import parse_spec

    _, run_spec = expand(parse_spec(spec))[position]
    if run_spec.run_id != run_id:  # the expansion is deterministic: never expected
        raise RuntimeError(f"position {position} of the spec is {run_spec.run_id}, not {run_id}")
    return replay_trace(run_spec.model_dump_json(), run_fn, target)


class ReplayQueueFull(Exception):
    """``limit`` replays are already running or waiting."""

    def __init__(self, limit: int) -> None:
        super().__init__(limit)
        self.limit = limit


class ReplayQueue:
    """At most ``limit`` replays admitted at once (running or waiting for a worker)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._pending: dict[str, asyncio.Future[Any]] = {}

    @property
    def pending(self) -> int:
        return len(self._pending)

    async def run(self, key: str, start: Callable[[], Awaitable[Any]]) -> Any:
        """Await the replay ``key`` (started by ``start`` unless one is under way).

        Raises :class:`ReplayQueueFull` when a new replay would pass the limit.
        """
        shared = self._pending.get(key)
        if shared is not None:
            return await asyncio.shield(shared)
        if len(self._pending) >= self.limit:
            raise ReplayQueueFull(self.limit)
        future: asyncio.Future[Any] = asyncio.ensure_future(start())
        self._pending[key] = future
        future.add_done_callback(lambda _: self._pending.pop(key, None))
        return await asyncio.shield(future)
