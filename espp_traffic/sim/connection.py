"""The one handle on a running SUMO: start, step, time, close, errors.

:class:`SumoConnection` owns the simulation. Code that talks to SUMO (the
world, its perception and insertion, the cut-in generators) is handed the
connection and reaches SUMO's API through :attr:`SumoConnection.vehicle`,
:attr:`~SumoConnection.simulation` and :attr:`~SumoConnection.vehicletype`,
never through a module of its own.

Two drivers with the same API:

* ``"libsumo"`` (default): SUMO runs inside this process, the fast way
  (``benchmarks/bench_sumo.py``). libsumo holds one simulation per process:
  starting a connection closes any other one still open (which then reports
  ``running`` false and refuses to step).
* ``"traci"``: SUMO runs as its own process and is driven over TraCI's socket,
  slower but the only way to watch a run live in ``sumo-gui`` (``gui=True``).
  The same one-at-a-time rule is kept, so either driver behaves alike.

Any SUMO exception inside :meth:`SumoConnection.start` or :meth:`SumoConnection.guarded`
becomes a :class:`~espp_traffic.world.WorldError` saying what was being done.
SUMO says why it refused to start (``Unknown from-node 'start' for edge
'road'``) in its own messages, not in the exception (``Process Error``):
:meth:`SumoConnection.start` adds those error lines to its error.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from types import ModuleType
from typing import Any, Literal, TypeVar

from espp_traffic.sim.network import sumo_binary
from espp_traffic.world import WorldError

Driver = Literal["libsumo", "traci"]
DRIVERS: tuple[Driver, ...] = ("libsumo", "traci")

_T = TypeVar("_T")

_active: SumoConnection | None = None  # the connection that holds SUMO now
#: characters of SUMO's own messages kept in a start error
_MESSAGE_CHARS = 1500
#: seconds the SUMO executable may take to say why it does not start
_MESSAGE_TIMEOUT_S = 30.0


def _sumo_messages(command: list[str]) -> str:
    """What SUMO says when started with ``command``: its error lines, on one line.

    libsumo keeps SUMO's messages in a buffered log written at some later
    point, so the reason a start failed is read from the ``sumo`` executable
    run with the same arguments (it stops at the same error, at once). ``""``
    when there is no executable or it says nothing in ``_MESSAGE_TIMEOUT_S``.
    """
    try:
        done = subprocess.run(
            [str(sumo_binary("sumo")), *command[1:]],
            capture_output=True,
            text=True,
            errors="replace",
            timeout=_MESSAGE_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    text = done.stderr + done.stdout
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("Error")]
    return " | ".join(lines)[-_MESSAGE_CHARS:]


def _module(driver: Driver) -> ModuleType:
    """The driver's Python module, imported on first use (only this package touches SUMO)."""
    if driver == "libsumo":
        import libsumo

        return libsumo
    import traci

    return traci


class SumoConnection:
    """One SUMO simulation: :meth:`start`, :meth:`step`, :meth:`time`, :meth:`close`.

    Parameters
    ----------
    driver
        ``"libsumo"`` (in-process) or ``"traci"`` (a SUMO process over a socket).
    gui
        Launch ``sumo-gui`` instead of ``sumo`` (``"traci"`` only).
    """

    def __init__(self, driver: Driver = "libsumo", *, gui: bool = False) -> None:
        if driver not in DRIVERS:
            raise ValueError(f"driver: {driver!r} is not one of {', '.join(DRIVERS)}")
        if gui and driver != "traci":
            raise ValueError("gui: sumo-gui needs the 'traci' driver")
        self.driver: Driver = driver
        self.gui = gui
        self._ls: ModuleType | None = None
        self._running = False

    # -------------------------------------------------------------- lifecycle
    @property
    def running(self) -> bool:
        """True from a successful :meth:`start` to :meth:`close` (or another start)."""
        return self._running and _active is self

    def _api(self) -> ModuleType:
        if self._ls is None:
            self._ls = _module(self.driver)
        return self._ls

    def errors(self) -> tuple[type[BaseException], ...]:
        """The exception types SUMO raises through this driver."""
        ls = self._api()
        return (ls.TraCIException, ls.FatalTraCIError)

    def start(self, command: list[str]) -> None:
        """Start SUMO with ``command`` (``command[0]`` is replaced by the executable).

        Closes any other open connection first. A failure to start is a
        :class:`WorldError` with SUMO's own messages (read from its error log).
        """
        global _active
        if self.running:
            raise WorldError("SumoConnection: start() while already running")
        if _active is not None:
            _active.close()
        ls = self._api()
        if self.driver == "libsumo" and ls.simulation.isLoaded():
            ls.close()  # a simulation left open by someone else in this process
        cmd = list(command)
        if self.driver == "traci":  # TraCI launches the executable itself
            cmd[0] = str(sumo_binary("sumo-gui" if self.gui else "sumo"))
        try:
            ls.start(cmd)
        except self.errors() as exc:
            self._close_quietly(ls)
            said = _sumo_messages(cmd)
            detail = f": {said}" if said else ""
            raise WorldError(f"SUMO failed to start: {exc}{detail}") from exc
        self._running = True
        _active = self

    def _close_quietly(self, ls: ModuleType) -> None:
        try:
            if self.driver == "traci" or ls.simulation.isLoaded():
                ls.close()
        except self.errors():
            pass
        except OSError:  # the TraCI socket of a SUMO process that died
            pass

    def close(self) -> None:
        """Close SUMO; safe to call twice and on a connection another start displaced."""
        global _active
        if _active is self:
            if self._ls is not None:
                self._close_quietly(self._ls)
            _active = None
        self._running = False

    # -------------------------------------------------------------- stepping
    def _live(self) -> ModuleType:
        if not self.running:
            raise WorldError("SUMO is not running (not started, closed, or displaced)")
        return self._api()

    def step(self) -> float:
        """One SUMO step; returns SUMO's time after it (s)."""
        ls = self._live()
        ls.simulationStep()
        return float(ls.simulation.getTime())

    def time(self) -> float:
        """SUMO's current time (s since its start)."""
        return float(self._live().simulation.getTime())

    def guarded(self, what: str, fn: Callable[..., _T], *args: Any, **kwargs: Any) -> _T:
        """``fn(*args, **kwargs)``; a SUMO exception becomes a :class:`WorldError` on ``what``."""
        try:
            return fn(*args, **kwargs)
        except self.errors() as exc:
            raise WorldError(f"SUMO failed while {what}: {exc}") from exc

    # -------------------------------------------------------------- SUMO's API
    @property
    def vehicle(self) -> Any:
        """SUMO's ``vehicle`` domain (``getPosition``, ``moveToXY``, ...)."""
        return self._live().vehicle

    @property
    def simulation(self) -> Any:
        """SUMO's ``simulation`` domain (``getTime``, ``getCollisions``, ...)."""
        return self._live().simulation

    @property
    def vehicletype(self) -> Any:
        """SUMO's ``vehicletype`` domain."""
        return self._live().vehicletype
