"""Straight multi-lane road with a hard shoulder, in the planner's frame.

Paper Sec. III: lanes are stacked upwards from the lower road boundary
``Y_l = 0`` (the right edge of the travel lanes) to the upper boundary ``Y_u``;
the emergency stopping lane (ESL, the hard shoulder) lies below ``Y_l`` down to
``Y_esl < 0``. The paper's road is two 4 m lanes (``Y_u = 8``, divider
``Y_c = 4``); it gives no shoulder width, so the default is 3.5 m, the upper end
of a real hard shoulder (2.5-3.5 m).

The SUMO layer builds a :class:`Road` from a network file
(``espp_traffic.sim.network``) so that planner and simulation share one source
of truth.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Road:
    """Lateral layout of a straight road.

    Parameters
    ----------
    lane_widths_m
        Widths of the travel lanes from right (lowest ``y``) to left.
    shoulder_width_m
        Width of the hard shoulder below ``y = 0``.
    x_start_m, x_end_m
        Longitudinal extent of the road in the planner frame.
    """

    lane_widths_m: tuple[float, ...] = (4.0, 4.0)
    shoulder_width_m: float = 3.5
    x_start_m: float = 0.0
    x_end_m: float = 3000.0

    def __post_init__(self) -> None:
        if not self.lane_widths_m:
            raise ValueError("lane_widths_m: at least one travel lane is required")
        for i, w in enumerate(self.lane_widths_m):
            if not 2.0 <= w <= 6.0:
                raise ValueError(f"lane_widths_m[{i}]: {w} m is outside [2, 6] m")
        if not 0.0 <= self.shoulder_width_m <= 6.0:
            raise ValueError(f"shoulder_width_m: {self.shoulder_width_m} m is outside [0, 6] m")
        if not self.x_end_m > self.x_start_m:
            raise ValueError("x_end_m: must be greater than x_start_m")

    @property
    def y_lower_m(self) -> float:
        """Lower (right) road boundary ``Y_l`` (always 0 in the planner frame)."""
        return 0.0

    @property
    def y_upper_m(self) -> float:
        """Upper (left) road boundary ``Y_u``."""
        return float(sum(self.lane_widths_m))

    @property
    def y_esl_m(self) -> float:
        """Outer edge of the shoulder ``Y_esl`` (negative)."""
        return -self.shoulder_width_m

    @property
    def lane_edges_m(self) -> tuple[float, ...]:
        """Lateral positions of all lane boundaries, from ``Y_l`` to ``Y_u``."""
        edges = [0.0]
        for w in self.lane_widths_m:
            edges.append(edges[-1] + w)
        return tuple(edges)

    @property
    def dividers_m(self) -> tuple[float, ...]:
        """Lane dividers ``Y_c,i`` (the inner boundaries)."""
        return self.lane_edges_m[1:-1]

    @property
    def lane_centres_m(self) -> tuple[float, ...]:
        e = self.lane_edges_m
        return tuple(0.5 * (a + b) for a, b in itertools.pairwise(e))

    @property
    def n_lanes(self) -> int:
        return len(self.lane_widths_m)

    def lane_index(self, y_m: float) -> int | None:
        """Travel lane holding ``y_m`` (0 = rightmost), ``-1`` on the shoulder,
        ``None`` off the pavement."""
        if self.y_esl_m <= y_m < 0.0:
            return -1
        e = self.lane_edges_m
        for i in range(self.n_lanes):
            if e[i] <= y_m < e[i + 1] or (i == self.n_lanes - 1 and y_m == e[-1]):
                return i
        return None
