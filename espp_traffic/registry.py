"""Named factories: the one registry behind planners and cut-in generators.

A :class:`Registry` maps names to factories. Built-ins are registered in code;
installed packages add theirs through an entry-point group (value: the
factory), read lazily the first time a name is looked up or listed, and
imported only when that name is made. Names appear in run ids and file names,
so they are 1-64 letters, digits, ``_``, ``.`` or ``-``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar

F = TypeVar("F", bound=Callable[..., object])


def check_name(name: object) -> str:
    """``name`` if it is a valid registry name, else a ``ValueError`` naming ``name``."""
    if not isinstance(name, str) or not 1 <= len(name) <= 64:
        raise ValueError(f"name: must be a string of 1-64 characters, got {name!r}")
    if not all(c.isalnum() or c in "_.-" for c in name):
        raise ValueError(f"name: {name!r} must be letters, digits, '_', '.', '-'")
    return name


class Registry(Generic[F]):
    """Factories of one kind (``kind``, e.g. ``"planner"``) by name.

    ``field`` is the scenario or spec field that names an entry, used in the
    error for an unknown name; ``group`` the entry-point group.
    """

    def __init__(self, kind: str, field: str, group: str, builtins: Mapping[str, F]) -> None:
        self.kind = kind
        self.field = field
        self.group = group
        self._builtins: dict[str, F] = dict(builtins)
        self._factories: dict[str, F] = dict(builtins)
        self._entry_points: dict[str, EntryPoint] | None = None

    def copy(self) -> Registry[F]:
        """A registry with the same factories whose entry points are read anew."""
        copy = Registry(self.kind, self.field, self.group, self._builtins)
        copy._factories = dict(self._factories)
        return copy

    def _plugins(self) -> dict[str, EntryPoint]:
        if self._entry_points is None:
            self._entry_points = {ep.name: ep for ep in entry_points(group=self.group)}
        return self._entry_points

    def register(self, name: str, factory: F, *, replace: bool = False) -> None:
        """Register ``factory`` under ``name``; a taken name is a ``ValueError`` unless
        ``replace`` is true."""
        check_name(name)
        if not callable(factory):
            raise ValueError(f"factory: must be callable (a {self.kind} factory)")
        if name in self.names() and not replace:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._plugins().pop(name, None)
        self._factories[name] = factory

    def registered_in_code(self) -> dict[str, F]:
        """The factories :meth:`register` added or replaced (not the built-ins, not
        the entry points), by name: what a new process lacks until it registers them."""
        return {
            name: f
            for name, f in self._factories.items()
            if self._builtins.get(name) is not f and name not in self._plugins()
        }

    def names(self) -> list[str]:
        """Every registered name (built-in, registered in code, or entry point), sorted."""
        return sorted(set(self._factories) | set(self._plugins()))

    def check(self, name: object) -> str:
        """``name`` if it is registered, else a ``ValueError`` naming the field."""
        known = self.names()
        if not isinstance(name, str) or name not in known:
            raise ValueError(
                f"{self.field}: unknown {self.kind} {name!r}; registered: {', '.join(known)}"
            )
        return name

    def factory(self, name: str) -> F:
        """The factory registered under ``name`` (an entry point is imported now)."""
        self.check(name)
        if name not in self._factories:
            loaded = self._plugins()[name].load()
            if not callable(loaded):
                raise ValueError(f"{self.kind} {name!r}: entry point is not a callable factory")
            self._factories[name] = loaded  # type: ignore[assignment]
        return self._factories[name]
