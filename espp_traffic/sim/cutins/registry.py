"""Cut-in generators by name: the built-ins and any registered by a user.

A generator is made by a factory that takes the run's
:class:`~espp_traffic.sim.cutins.base.CutinContext` and returns a
:class:`~espp_traffic.sim.cutins.base.CutinGenerator`. Register one in code
with :func:`register_cutin`, or from an installed package through the
``espp_traffic.cutins`` entry-point group (value: the factory), read lazily the
first time a name is looked up or listed. A scenario names its generator in
``ScenarioParams.cutin``. Importing this module does not start SUMO.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points

from espp_traffic.sim.cutins.base import CutinContext, CutinGenerator
from espp_traffic.sim.cutins.scripted import ScriptedCutin
from espp_traffic.sim.cutins.sumo import SumoCutin

__all__ = [
    "ENTRY_POINT_GROUP",
    "CutinFactory",
    "check_cutin_name",
    "cutin_names",
    "make_cutin",
    "register_cutin",
]

ENTRY_POINT_GROUP = "espp_traffic.cutins"

CutinFactory = Callable[[CutinContext], CutinGenerator]


def _scripted(ctx: CutinContext) -> CutinGenerator:
    return ScriptedCutin(ctx)


def _sumo(ctx: CutinContext) -> CutinGenerator:
    if ctx.config.lateral_resolution_m is None:
        raise ValueError("lateral_resolution_m: the 'sumo' cut-in needs the sublane model")
    return SumoCutin(ctx)


_REGISTRY: dict[str, CutinFactory] = {"scripted": _scripted, "sumo": _sumo}
_entry_points_loaded = False


class _LazyEntryPoint:
    """Defers importing an entry point's module until the generator is made."""

    def __init__(self, name: str, load: Callable[[], object]) -> None:
        self.name = name
        self._load = load

    def __call__(self, ctx: CutinContext) -> CutinGenerator:
        factory = self._load()
        if not callable(factory):
            raise ValueError(f"cut-in {self.name!r}: entry point is not a callable factory")
        return factory(ctx)  # type: ignore[no-any-return]


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _REGISTRY:
            _REGISTRY[ep.name] = _LazyEntryPoint(ep.name, ep.load)


def register_cutin(name: str, factory: CutinFactory, *, replace: bool = False) -> None:
    """Register ``factory`` (context -> generator) under ``name``.

    A name already taken is a ``ValueError`` unless ``replace`` is true.
    """
    if not isinstance(name, str) or not name or len(name) > 64:
        raise ValueError(f"name: must be a string of 1-64 characters, got {name!r}")
    if not all(c.isalnum() or c in "_.-" for c in name):
        raise ValueError(f"name: {name!r} must be letters, digits, '_', '.', '-'")
    if not callable(factory):
        raise ValueError("factory: must be callable with the cut-in context")
    _load_entry_points()
    if name in _REGISTRY and not replace:
        raise ValueError(f"cut-in {name!r} is already registered")
    _REGISTRY[name] = factory


def cutin_names() -> list[str]:
    """Every registered cut-in generator name, sorted."""
    _load_entry_points()
    return sorted(_REGISTRY)


def check_cutin_name(name: object) -> str:
    """``name`` if a generator is registered under it, else a ``ValueError`` naming ``cutin``."""
    known = cutin_names()
    if not isinstance(name, str) or name not in known:
        raise ValueError(
            f"cutin: unknown cut-in generator {name!r}; registered: {', '.join(known)}"
        )
    return name


def make_cutin(name: str, ctx: CutinContext) -> CutinGenerator:
    """A new generator by name for the run of ``ctx``; an unknown name is a ``ValueError``."""
    return _REGISTRY[check_cutin_name(name)](ctx)
