"""Conversions between SUMO's vehicle conventions and the planner's.

SUMO reports a vehicle's position as the centre of its front bumper and its
angle in degrees clockwise from north (``+y``); the planner wants the
geometric centre of the body and the heading in radians counter-clockwise from
``+x``, in the planner frame (:class:`espp_traffic.sim.network.Frame`). The
ego is a special case: its :class:`~espp_traffic.types.EgoState` is the centre
of gravity, whose offset to the geometric centre is
:func:`espp_traffic.geometry.centre_offset_m`.

All maps are exact inverses of one another (up to rounding), which the tests
check by round trips::

    heading = pi/2 - radians(angle)          (wrapped to (-pi, pi])
    angle   = 90 - degrees(heading)          (wrapped to [0, 360))
    centre  = front - L/2 * (cos heading, sin heading)
"""

from __future__ import annotations

import math

from espp_traffic.geometry import centre_offset_m
from espp_traffic.sim.network import Frame


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to ``(-pi, pi]``."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def sumo_angle_to_heading_rad(angle_deg: float) -> float:
    """SUMO's compass angle (deg, clockwise from north) to a heading (rad, CCW from +x)."""
    return wrap_pi(math.radians(90.0 - angle_deg))


def heading_to_sumo_angle_deg(heading_rad: float) -> float:
    """A heading (rad, CCW from +x) to SUMO's compass angle (deg, clockwise from north)."""
    a = math.fmod(90.0 - math.degrees(heading_rad), 360.0)
    return a + 360.0 if a < 0.0 else a


def front_to_centre(
    x_front_m: float, y_front_m: float, heading_rad: float, length_m: float
) -> tuple[float, float]:
    """Geometric centre of a body of ``length_m`` whose front-bumper centre is given."""
    h = 0.5 * length_m
    return x_front_m - h * math.cos(heading_rad), y_front_m - h * math.sin(heading_rad)


def centre_to_front(
    x_m: float, y_m: float, heading_rad: float, length_m: float
) -> tuple[float, float]:
    """Front-bumper centre of a body of ``length_m`` whose geometric centre is given."""
    h = 0.5 * length_m
    return x_m + h * math.cos(heading_rad), y_m + h * math.sin(heading_rad)


def sumo_to_planner(
    frame: Frame, x_sumo_m: float, y_sumo_m: float, angle_deg: float, length_m: float
) -> tuple[float, float, float]:
    """SUMO pose (front bumper, compass degrees) to planner ``(x_m, y_m, heading_rad)``.

    The planner position is the geometric centre.
    """
    heading = sumo_angle_to_heading_rad(angle_deg)
    xf, yf = frame.to_planner(x_sumo_m, y_sumo_m)
    x, y = front_to_centre(xf, yf, heading, length_m)
    return x, y, heading


def planner_to_sumo(
    frame: Frame, x_m: float, y_m: float, heading_rad: float, length_m: float
) -> tuple[float, float, float]:
    """Planner pose (geometric centre, rad) to SUMO ``(x, y, angle_deg)`` (front bumper)."""
    xf, yf = centre_to_front(x_m, y_m, heading_rad, length_m)
    xs, ys = frame.to_sumo(xf, yf)
    return xs, ys, heading_to_sumo_angle_deg(heading_rad)


def cg_to_sumo(
    frame: Frame,
    x_cg_m: float,
    y_cg_m: float,
    heading_rad: float,
    lf_m: float,
    lr_m: float,
    length_m: float,
) -> tuple[float, float, float]:
    """Ego CG pose (planner frame) to SUMO's front bumper and compass angle.

    The geometric centre lies ``(l_f - l_r) / 2`` ahead of the CG
    (:func:`espp_traffic.geometry.centre_offset_m`, equal overhangs).
    """
    off = centre_offset_m(lf_m, lr_m)
    xc = x_cg_m + off * math.cos(heading_rad)
    yc = y_cg_m + off * math.sin(heading_rad)
    return planner_to_sumo(frame, xc, yc, heading_rad, length_m)


def sumo_to_cg(
    frame: Frame,
    x_sumo_m: float,
    y_sumo_m: float,
    angle_deg: float,
    lf_m: float,
    lr_m: float,
    length_m: float,
) -> tuple[float, float, float]:
    """SUMO front bumper and compass angle to the ego's CG pose (planner frame)."""
    xc, yc, heading = sumo_to_planner(frame, x_sumo_m, y_sumo_m, angle_deg, length_m)
    off = centre_offset_m(lf_m, lr_m)
    return xc - off * math.cos(heading), yc - off * math.sin(heading), heading
