"""The trace endpoint's two bounds: run ids indexed once per spec, replays queued up to a limit.

``RunIndex`` expands a job's spec once (``espp_traffic.batch.expand``) into
``run_id -> (scenario index, RunSpec JSON)`` and keeps the indexes of the last
``max_specs`` specs by ``spec_hash``: a request for a run, known or not, is a
dictionary look-up after the first (at 100,000 runs the expansion takes seconds).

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
    """``run_id -> (scenario index, RunSpec JSON)`` per spec hash, the last ``max_specs``."""

    def __init__(self, max_specs: int = 4) -> None:
        self.max_specs = max_specs
        self.builds = 0  # expansions done (what the bound saves is visible in tests)
        self._indexes: OrderedDict[str, dict[str, tuple[int, str]]] = OrderedDict()
        self._lock = threading.Lock()

    def find(self, spec: dict[str, Any], spec_hash: str, run_id: str) -> tuple[int, str] | None:
        """The run's scenario index and ``RunSpec`` as JSON, or ``None`` (blocking: call
        it in a thread)."""
        with self._lock:  # one expansion per spec, even for concurrent first requests
            index = self._indexes.get(spec_hash)
            if index is None:
                index = self._build(spec)
                self._indexes[spec_hash] = index
                while len(self._indexes) > self.max_specs:
                    self._indexes.popitem(last=False)
            self._indexes.move_to_end(spec_hash)
        return index.get(run_id)

    def _build(self, spec: dict[str, Any]) -> dict[str, tuple[int, str]]:
        from espp_traffic.batch import expand
        from espp_traffic.batch.spec import parse_spec

        self.builds += 1
        return {rs.run_id: (i, rs.model_dump_json()) for i, rs in expand(parse_spec(spec))}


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
