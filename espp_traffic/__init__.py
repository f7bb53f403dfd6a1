"""espp-traffic: traffic-level evaluation of emergency path planners.

The package is layered (see ``docs/architecture.md``):

* ``road``, ``types``, ``vehicle``, ``control``, ``planning`` -- the planner stack,
  pure numpy/OSQP, never importing SUMO or the web framework;
* ``harness`` -- the paper's scene in a plain-Python closed loop;
* ``sim`` -- the SUMO co-simulation (the only layer that imports libsumo);
* ``batch`` -- scenario specs, sampling, execution and statistics;
* ``cli`` -- the ``espp-traffic`` command.

For notebooks, :func:`load_results` reads a results folder as typed DataFrames.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from espp_traffic._version import __version__

if TYPE_CHECKING:
    from espp_traffic.batch.results import Results

__all__ = ["__version__", "load_results"]


def load_results(results_dir: str | Path) -> Results:
    """A results folder as typed DataFrames: ``runs``, ``summary``, ``comparison``
    (computed in memory when the folder lacks the file) and ``events`` (``None``
    without ``events.csv``); see :class:`espp_traffic.batch.results.Results`.

    Importing ``espp_traffic`` stays light: pandas and the batch layer are loaded
    on the first call.
    """
    from espp_traffic.batch.results import load_results as _load

    return _load(results_dir)
