"""The cut-in's severity, measured once for every world: start, crossing, gap, TTC, peak.

One :class:`CutinSeverityMonitor` fills a world's
:class:`~espp_traffic.world.CutinInfo`; the plain-Python harness
(:class:`espp_traffic.harness.SceneWorld`) and the SUMO cut-in generators
(:mod:`espp_traffic.sim.cutins`) feed it the same way: :meth:`~CutinSeverityMonitor.start`
when the cutter begins to move laterally, then :meth:`~CutinSeverityMonitor.update`
at every control step with the ego and the cutter as perceived at that step.

* **Crossing.** The cutter crosses into the ego's lane when its near side
  (``y - width / 2``) reaches the ego lane's left edge. The crossing time is
  interpolated linearly between the two control steps that bracket it, and so
  are the gap and the closing speed at the crossing; at the first sample after
  the start, or when the previous sample was already inside the lane, the
  current sample is taken as it is.
* **Gap** is bumper to bumper along the road: the cutter's rear
  (``x - length / 2``) minus the ego's front (:func:`ego_front_x_m`).
* **Closing speed** is the ego's road-frame longitudinal velocity
  (:meth:`~espp_traffic.types.EgoState.world_velocity`) minus the cutter's;
  ``ttc_at_cross_s = gap / closing`` when both are positive, else None.
* **Peak lateral speed** is the largest ``|lat_speed_mps|`` of the cutter over
  the updates from the start on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from espp_traffic.geometry import body_box
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.vehicle.params import VehicleParams
from espp_traffic.world import CUTTER_ID, CutinInfo

_T_EPS_S = 1e-9  # an update this much before the start still counts as at the start


def ego_front_x_m(ego: EgoState, params: VehicleParams) -> float:
    """Road ``x`` of the ego's front bumper centre, from its CG state."""
    p = params
    b = body_box(ego.x_m, ego.y_m, ego.heading_rad, p.lf_m, p.lr_m, p.length_m, p.width_m)
    return b.x_m + 0.5 * p.length_m * math.cos(ego.heading_rad)


def bumper_gap_m(ego_front_x_m: float, cutter: ObstacleState) -> float:
    """Gap from the ego's front bumper to the cutter's rear bumper, along the road."""
    return (cutter.x_m - 0.5 * cutter.length_m) - ego_front_x_m


@dataclass(frozen=True, slots=True)
class _Sample:
    """What the crossing interpolation needs from one control step."""

    t_s: float
    near_side_m: float
    gap_m: float
    closing_mps: float


class CutinSeverityMonitor:
    """Fills a :class:`~espp_traffic.world.CutinInfo` as the cut-in happens.

    Parameters
    ----------
    ego_params
        The ego's body (its front bumper is found from its CG state).
    lane_edge_m
        Road ``y`` of the ego lane's left edge, the boundary the cutter crosses.
    cutter_id
        The cutter's vehicle id, recorded in the info.
    """

    def __init__(
        self, ego_params: VehicleParams, lane_edge_m: float, cutter_id: str = CUTTER_ID
    ) -> None:
        if not math.isfinite(lane_edge_m):
            raise ValueError(f"lane_edge_m: {lane_edge_m} must be finite")
        self.ego_params = ego_params
        self.lane_edge_m = lane_edge_m
        self.info = CutinInfo(cutter_id=cutter_id)
        self._prev: _Sample | None = None

    @property
    def started(self) -> bool:
        return self.info.start_time_s is not None

    @property
    def crossed(self) -> bool:
        return self.info.cross_time_s is not None

    def start(self, t_s: float) -> None:
        """The cutter begins to move laterally at ``t_s``."""
        self.info.start_time_s = t_s
        self.info.peak_lat_speed_mps = 0.0

    def update(self, t_s: float, ego: EgoState, cutter: ObstacleState | None) -> float | None:
        """One control step; returns the crossing time when the cutter crossed at this step.

        Ignored before the start and while the cutter is not perceived.
        """
        info = self.info
        t0 = info.start_time_s
        if t0 is None or t_s < t0 - _T_EPS_S or cutter is None:
            return None
        info.peak_lat_speed_mps = max(info.peak_lat_speed_mps, abs(cutter.lat_speed_mps))
        sample = _Sample(
            t_s,
            cutter.y_m - 0.5 * cutter.width_m,
            bumper_gap_m(ego_front_x_m(ego, self.ego_params), cutter),
            ego.world_velocity()[0] - cutter.vx_mps,
        )
        edge = self.lane_edge_m
        t_cross: float | None = None
        if info.cross_time_s is None and sample.near_side_m <= edge:
            prev = self._prev
            if prev is None or prev.near_side_m <= edge:
                f = 1.0
                prev = sample
            else:
                f = (prev.near_side_m - edge) / (prev.near_side_m - sample.near_side_m)
            t_cross = prev.t_s + f * (sample.t_s - prev.t_s)
            gap = prev.gap_m + f * (sample.gap_m - prev.gap_m)
            closing = prev.closing_mps + f * (sample.closing_mps - prev.closing_mps)
            info.cross_time_s = t_cross
            info.gap_at_cross_m = gap
            info.ttc_at_cross_s = gap / closing if closing > 0.0 and gap > 0.0 else None
        self._prev = sample
        return t_cross
