"""How a SUMO world is run, beyond the scenario: one frozen, validated options object.

The scenario (:class:`~espp_traffic.schema.ScenarioParams`) says *what* is
simulated and is recorded in every result row; :class:`SumoOptions` says *how*
the co-simulation is staged (takeover, trigger, SUMO's command line, outputs)
and is the same for a whole study. Every field is checked on its own here
(``ValueError`` naming the field); what depends on the scenario or the network
(``sumo_step_s`` against ``control_period_s``, the ``ttc`` trigger against the
cutter's speed, ``ego_lane`` and ``ego_start_x_m`` against the road) is checked
when the world is built (:class:`espp_traffic.sim.world.SumoWorld`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from espp_traffic.control.mpc import CONTROL_PERIOD_S
from espp_traffic.sim.connection import DRIVERS, Driver
from espp_traffic.sim.traffic import TrafficParams

#: The files a run with ``replay_dir`` writes there (``SumoOptions.replay_dir``).
REPLAY_FCD = "fcd.xml"
REPLAY_VTYPES = "vtypes.add.xml"
REPLAY_INFO = "replay.json"

Trigger = Literal["gap", "ttc"]
TRIGGERS: tuple[Trigger, ...] = ("gap", "ttc")


def _in(name: str, value: float, low: float, high: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and low <= value <= high):
        raise ValueError(f"{name}: {value} {unit} is outside [{low:g}, {high:g}] {unit}")


@dataclass(frozen=True, slots=True)
class SumoOptions:
    """The staging of a SUMO run (``SumoWorld(spec, options)``).

    Parameters
    ----------
    control_period_s
        The loop's control period; the scenario's ``sumo_step_s`` must be a
        whole multiple of it.
    fcd_file
        Write SUMO's floating-car data (every vehicle, every step) there.
    replay_dir
        Write what replaying the run in SUMO needs into this folder (created):
        the FCD (``fcd.xml``), the vTypes it names as an additional file
        (``vtypes.add.xml``) and ``replay.json`` (the network file, the step
        length, the lateral resolution, the frame offsets and SUMO's times at
        the ego's insertion and at the takeover), written at the takeover.
        :func:`espp_traffic.export.sumo_bundle.write_bundle` makes a replay
        bundle of them (``docs/sumo.md``). Not together with ``fcd_file``.
    takeover_time_s, takeover_distance_m
        The takeover comes ``takeover_time_s`` after the ego's insertion, or,
        when ``takeover_distance_m`` is given, once the ego has driven that far.
    cutin_lead_s
        Nominal time from the takeover to the cut-in's trigger (the harness's
        ``lead_in_s``).
    trigger, trigger_ttc_s
        ``"gap"``: the cut-in starts when the cutter's rear is ``gap_m`` ahead
        of the ego's front. ``"ttc"``: when ``gap / closing speed`` falls to
        ``trigger_ttc_s`` (needs a slower cutter, ``cutter_rel_speed_mps < 0``).
    cutin_timeout_s
        No cut-in by this time after the takeover is a
        :class:`~espp_traffic.world.WorldError`.
    lateral_resolution_m
        SUMO's ``--lateral-resolution`` (sublane model); None switches the
        sublane model off (then the ``sumo`` cut-in is not available).
    ego_start_x_m
        Where the ego's front is inserted (road ``x``).
    ego_lane
        The ego's travel lane (0 = rightmost); the cutter comes from the lane
        to its left.
    traffic
        Driver parameters of the background traffic.
    sumo_args
        Extra command-line options for SUMO.
    driver, gui
        How SUMO is reached (:class:`~espp_traffic.sim.connection.SumoConnection`):
        ``"libsumo"`` in-process, or ``"traci"`` over a socket, which can show
        the run live in ``sumo-gui`` (``gui=True``).
    """

    control_period_s: float = CONTROL_PERIOD_S  # paper Table II, T_s
    fcd_file: Path | None = None
    replay_dir: Path | None = None
    takeover_time_s: float = 1.0
    takeover_distance_m: float | None = None
    cutin_lead_s: float = 1.0
    trigger: Trigger = "gap"
    trigger_ttc_s: float | None = None
    cutin_timeout_s: float = 20.0
    lateral_resolution_m: float | None = 0.8
    ego_start_x_m: float = 600.0
    ego_lane: int = 0
    traffic: TrafficParams = field(default_factory=TrafficParams)
    sumo_args: tuple[str, ...] = ()
    driver: Driver = "libsumo"
    gui: bool = False

    def __post_init__(self) -> None:
        _in("control_period_s", self.control_period_s, 1e-4, 0.1, "s")
        if self.fcd_file is not None and not isinstance(self.fcd_file, Path):
            object.__setattr__(self, "fcd_file", Path(self.fcd_file))
        if self.replay_dir is not None:
            if not isinstance(self.replay_dir, Path):
                object.__setattr__(self, "replay_dir", Path(self.replay_dir))
            if self.fcd_file is not None:
                raise ValueError(
                    "replay_dir: the FCD goes to replay_dir/fcd.xml; give fcd_file or "
                    "replay_dir, not both"
                )
        _in("takeover_time_s", self.takeover_time_s, 0.0, 60.0, "s")
        if self.takeover_distance_m is not None:
            _in("takeover_distance_m", self.takeover_distance_m, 0.0, 2000.0, "m")
        _in("cutin_lead_s", self.cutin_lead_s, 0.0, 30.0, "s")
        if self.trigger not in TRIGGERS:
            raise ValueError(f"trigger: {self.trigger!r} is not one of 'gap', 'ttc'")
        if self.trigger == "ttc" and (
            self.trigger_ttc_s is None or not 0.1 <= self.trigger_ttc_s <= 30.0
        ):
            raise ValueError(f"trigger_ttc_s: {self.trigger_ttc_s} must lie in [0.1, 30] s")
        if not self.cutin_lead_s < self.cutin_timeout_s <= 120.0:
            raise ValueError(
                f"cutin_timeout_s: {self.cutin_timeout_s} s must lie in (cutin_lead_s, 120] s"
            )
        if self.lateral_resolution_m is not None:
            _in("lateral_resolution_m", self.lateral_resolution_m, 0.05, 4.0, "m")
        _in("ego_start_x_m", self.ego_start_x_m, 50.0, math.inf, "m")
        if isinstance(self.ego_lane, bool) or not isinstance(self.ego_lane, int):
            raise ValueError(f"ego_lane: {self.ego_lane!r} must be a lane index (int)")
        if self.ego_lane < 0:
            raise ValueError(f"ego_lane: {self.ego_lane} must be 0 or more")
        if not isinstance(self.traffic, TrafficParams):
            raise ValueError("traffic: must be a TrafficParams")
        object.__setattr__(self, "sumo_args", tuple(self.sumo_args))
        if not all(isinstance(a, str) for a in self.sumo_args):
            raise ValueError(f"sumo_args: every item must be a string, got {self.sumo_args!r}")
        if self.driver not in DRIVERS:
            raise ValueError(f"driver: {self.driver!r} is not one of {', '.join(DRIVERS)}")
        if self.gui and self.driver != "traci":
            raise ValueError("gui: sumo-gui needs driver 'traci'")

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> SumoOptions:
        """Options from keyword values (e.g. a runner's ``**options``); unknown names refused."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"{unknown[0]}: not a SUMO world option; known: {', '.join(sorted(known))}"
            )
        return cls(**values)
