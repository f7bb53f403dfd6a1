"""The Dask workers' share of the compiled kernels' on-disk cache.

A local pool's workers are started with :func:`~espp_traffic.batch.executor.kernel_cache_env`
in their environment; a Dask worker is started by its cluster, not by the batch, so
:func:`~espp_traffic.batch.executor.run_batch` registers :class:`KernelCachePlugin` with
the client instead: on every worker, present and future, it applies the same rule in
the worker's own environment and on the worker's own install (its package folder, its
user cache), before the worker imports the planners' kernels. A kernel compiled once
(by any process using that folder) is then loaded by every worker instead of being
compiled again at its start-up. Imported only when a batch goes to Dask.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from distributed import WorkerPlugin

__all__ = ["KernelCachePlugin"]


class KernelCachePlugin(WorkerPlugin):  # type: ignore[misc]
    """Runs ``apply`` on every worker at its set-up.

    ``apply`` is :func:`espp_traffic.batch.executor.apply_kernel_cache_env` (given by the
    executor, which imports this module: it sets ``NUMBA_CACHE_DIR`` on the worker as
    the local pool does for its workers, and nothing when numba's own place serves).
    """

    name = "espp-traffic-kernel-cache"

    def __init__(self, apply: Callable[[], object]) -> None:
        self.apply = apply

    def setup(self, worker: Any) -> None:
        self.apply()
