"""espp-traffic: traffic-level evaluation of emergency path planners.

The package is layered (see ``docs/architecture.md``):

* ``road``, ``types``, ``vehicle``, ``control``, ``planning`` -- the planner stack,
  pure numpy/OSQP, never importing SUMO or the web framework;
* ``harness`` -- the paper's scene in a plain-Python closed loop;
* ``sim`` -- the SUMO co-simulation (the only layer that imports libsumo);
* ``batch`` -- scenario specs, sampling, execution and statistics;
* ``cli`` -- the ``espp-traffic`` command.
"""

__version__ = "0.1.0"
