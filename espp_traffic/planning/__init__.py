"""The paper's planners: adaptive potential field, emergency trigger, ESPP path.

Pure numpy/scipy/osqp. Public API: the :class:`Planner` protocol and
:class:`StepRecord`, :class:`PlannerConfig` with its parameter sets, and the
registry (:func:`make_planner`, :func:`register_planner`, :func:`planner_names`).
"""

from espp_traffic.planning.params import APFParams, EsppParams, PlannerConfig
from espp_traffic.planning.planners import (
    Planner,
    PlannerVariant,
    PotentialFieldPlanner,
    StepRecord,
)
from espp_traffic.planning.registry import (
    ENTRY_POINT_GROUP,
    make_planner,
    planner_names,
    register_planner,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "APFParams",
    "EsppParams",
    "Planner",
    "PlannerConfig",
    "PlannerVariant",
    "PotentialFieldPlanner",
    "StepRecord",
    "make_planner",
    "planner_names",
    "register_planner",
]
