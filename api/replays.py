"""The trace endpoint's two bounds: run ids looked up by position, replays queued up to a limit.

``RunIndex`` keeps, for the last ``max_specs`` specs (by ``spec_hash``), the
batch layer's lazy sequence of their runs (:class:`espp_traffic.batch.sampling.BatchRuns`):
a run id is parsed into its position (:meth:`~espp_traffic.batch.sampling.BatchRuns.index_of`,
O(1)), so a look-up, known id or not, never builds the run list, at any batch size.
The replay itself, in a worker process, builds the one ``RunSpec`` at that
position (:func:`replay_run`).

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
    """``run_id -> position in the spec's runs`` per spec hash, the last ``max_specs``."""

    def __init__(self, max_specs: int = 4) -> None:
        self.max_specs = max_specs
        self._runs: OrderedDict[str, Any] = OrderedDict()
        self._lock = threading.Lock()

    def find(self, spec: dict[str, Any], spec_hash: str, run_id: str) -> int | None:
        """The run's position in the spec's runs, or ``None`` (call it in a thread: the
        first look-up of a spec parses it)."""
        with self._lock:
            runs = self._runs.get(spec_hash)
            if runs is None:
                runs = self._build(spec)
                self._runs[spec_hash] = runs
                while len(self._runs) > self.max_specs:
                    self._runs.popitem(last=False)
            self._runs.move_to_end(spec_hash)
        return runs.index_of(run_id)  # type: ignore[no-any-return]

    @staticmethod
    def _build(spec: dict[str, Any]) -> Any:
        from espp_traffic.batch.sampling import BatchRuns
        from espp_traffic.batch.spec import parse_spec

        return BatchRuns(parse_spec(spec))


def replay_run(
    spec: dict[str, Any], position: int, run_id: str, run_fn: str | None, target: str
) -> str:
    """Worker-process entry: the run at ``position`` of the spec's runs replayed with its
    trace into ``target`` (:func:`api.results.replay_trace`); returns the path written."""
    from api.results import replay_trace
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.spec import parse_spec

    _, run_spec = BatchRuns(parse_spec(spec))[position]
    if run_spec.run_id != run_id:  # the sequence is deterministic: never expected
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
