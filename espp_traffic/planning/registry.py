"""Planners by name: the built-ins and any registered by a user.

A user planner is any object with the :class:`~espp_traffic.planning.Planner`
methods, made by a zero-argument factory. Register it in code with
:func:`register_planner`, or from an installed package through the
``espp_traffic.planners`` entry-point group (value: the factory), which is
read lazily the first time a name is looked up or listed.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points

from espp_traffic.planning.planners import BUILTIN_PLANNERS
from espp_traffic.planning.protocol import Planner

__all__ = [
    "ENTRY_POINT_GROUP",
    "PlannerFactory",
    "make_planner",
    "planner_names",
    "register_planner",
]

ENTRY_POINT_GROUP = "espp_traffic.planners"

PlannerFactory = Callable[[], Planner]
"""A zero-argument callable that makes a new planner."""

_REGISTRY: dict[str, PlannerFactory] = dict(BUILTIN_PLANNERS)
_entry_points_loaded = False


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _REGISTRY:
            _REGISTRY[ep.name] = _LazyEntryPoint(ep.name, ep.load)


class _LazyEntryPoint:
    """Defers importing an entry point's module until the planner is made."""

    def __init__(self, name: str, load: Callable[[], object]) -> None:
        self.name = name
        self._load = load

    def __call__(self) -> Planner:
        factory = self._load()
        if not callable(factory):
            raise ValueError(f"planner {self.name!r}: entry point is not a callable factory")
        return factory()  # type: ignore[no-any-return]


def register_planner(name: str, factory: PlannerFactory, *, replace: bool = False) -> None:
    """Register ``factory`` (zero arguments, returns a planner) under ``name``.

    A name already taken is a ``ValueError`` unless ``replace`` is true.
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name: must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise ValueError("factory: must be callable with no arguments")
    _load_entry_points()
    if name in _REGISTRY and not replace:
        raise ValueError(f"planner {name!r} is already registered")
    _REGISTRY[name] = factory


def planner_names() -> list[str]:
    """Every registered planner name, sorted."""
    _load_entry_points()
    return sorted(_REGISTRY)


def make_planner(name: str) -> Planner:
    """A new planner by name; an unknown name is a ``ValueError`` listing the known ones."""
    _load_entry_points()
    try:
        factory = _REGISTRY[name]
    except KeyError:
        known = ", ".join(sorted(_REGISTRY))
        raise ValueError(f"planner {name!r} is unknown; known planners: {known}") from None
    return factory()
