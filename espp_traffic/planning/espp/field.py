r"""ESPP field and its waypoints (paper Sec. IV-D; Eq. 19-21, Algorithm 2 lines 7-11).

Step 7 of the pipeline in :mod:`espp_traffic.planning.espp`: two walls along
the fitted path (Eq. 19-20, :class:`EsppWallTerm`), the attraction to a
temporary target on the path (Eq. 21, :class:`AttractTerm`), and gradient
descent on that field with the APF's lane, upper-edge and obstacle terms
(:func:`espp_waypoints`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from espp_traffic.planning.apf import FieldTerm, PotentialField
from espp_traffic.planning.espp.path import EsppPath
from espp_traffic.planning.params import EsppParams

__all__ = ["AttractTerm", "EsppWallTerm", "espp_waypoints"]


@dataclass(frozen=True, slots=True)
class EsppWallTerm:
    r"""One ESPP wall, Eq. (19) (``side = +1``, right wall) or Eq. (20) (``-1``, left).

    The walls are the curve shifted by the corridor half-width ``h``:
    :math:`f_{cr} = f_c - h`, :math:`f_{cl} = f_c + h`. With
    :math:`g = y - f_{cr}(x)` (right) or :math:`y - f_{cl}(x)` (left), the
    signed vertical distance, the terms are
    :math:`A_e (1 - e^{-b_w g})^2` and :math:`A_e (1 - e^{b_w g})^2`. The
    paper's square-root expression is a distance from the wall along its
    normal; the vertical distance used here equals it to first order in the
    path slope (the ESPP's slope is at most ``e_psi`` plus the curvature
    bound) and keeps the gradient in closed form. Inside the corridor each
    term rises from 0 at its wall towards :math:`A_e`; outside it grows
    exponentially. The sum of the two has its minimum on the curve only if
    :math:`b_w h < \ln 2` (its second derivative there is
    :math:`4 A_e b_w^2 e^{-b_w h}(2 e^{-b_w h} - 1)`); the defaults
    (:math:`b_w = 0.6`, :math:`h = 0.5`) satisfy it.
    """

    path: EsppPath
    side: int
    a_e: float
    b_w: float
    half_width_m: float

    def value_grad(self, x: float, y: float) -> tuple[float, float, float]:
        xv, yv = self.path.to_vehicle(x, y)
        return self.at_vehicle(xv, yv, self.path.f(xv), self.path.df(xv))

    def at_vehicle(self, xv: float, yv: float, f: float, df: float) -> tuple[float, float, float]:
        """:meth:`value_grad` from the vehicle-frame point and ``f``, ``df`` there
        (shared by both walls when they are evaluated together)."""
        g = yv - f + self.side * self.half_width_m
        dg_dx = -df
        if self.side > 0:
            e = math.exp(-self.b_w * g)
            u = self.a_e * (1.0 - e) ** 2  # Eq. (19)
            du_dg = 2.0 * self.a_e * (1.0 - e) * self.b_w * e
        else:
            e = math.exp(self.b_w * g)
            u = self.a_e * (1.0 - e) ** 2  # Eq. (20)
            du_dg = -2.0 * self.a_e * (1.0 - e) * self.b_w * e
        gx, gy = self.path.rotate_grad(du_dg * dg_dx, du_dg)
        return u, gx, gy


@dataclass(frozen=True, slots=True)
class AttractTerm:
    """Eq. (21): ``xi / 2 * D^2`` to a fixed point ``(x_t, y_t)`` (road frame)."""

    x_t_m: float
    y_t_m: float
    xi: float

    def value_grad(self, x: float, y: float) -> tuple[float, float, float]:
        dx, dy = x - self.x_t_m, y - self.y_t_m
        return 0.5 * self.xi * (dx * dx + dy * dy), self.xi * dx, self.xi * dy  # Eq. (21)


def espp_waypoints(
    base_terms: Sequence[FieldTerm],
    path: EsppPath,
    x0_m: float,
    y0_m: float,
    *,
    n: int,
    step_m: float,
    psi_max_rad: float,
    lookahead_m: float,
    params: EsppParams,
    psi0_rad: float = 0.0,
    max_turn_rad: float = math.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gradient descent on the ESPP field (Algorithm 2, lines 7-11).

    The field is ``base_terms`` (the APF without its lower edge and target
    terms) plus the two walls and the attraction to a temporary target on
    the curve ``lookahead_m`` ahead of the current waypoint (its ``x`` held
    at the stop point once the look-ahead passes it). Steps as in Eq. (9),
    with the same heading and turn limits as
    :func:`~espp_traffic.planning.apf.apf_waypoints`.
    Returns waypoint ``x``, ``y`` and step headings (road frame).
    """
    right = EsppWallTerm(path, +1, params.a_e, params.b_w_per_m, params.corridor_half_width_m)
    left = EsppWallTerm(path, -1, params.a_e, params.b_w_per_m, params.corridor_half_width_m)
    base = PotentialField(base_terms)
    xs = np.empty(n)
    ys = np.empty(n)
    ps = np.empty(n)
    x, y = x0_m, y0_m
    prev = psi0_rad
    for k in range(n):
        xv, yv = path.to_vehicle(x, y)
        xt_v = min(xv + lookahead_m, path.x_sp_m)
        xt, yt = path.to_road(xt_v, path.f(xt_v))
        # the base field, then the two walls (Eq. 19-20) at the same curve point
        _, gx, gy = base.value_grad(x, y)
        fv, dfv = path.f(xv), path.df(xv)
        _, wx, wy = right.at_vehicle(xv, yv, fv, dfv)
        gx += wx
        gy += wy
        _, wx, wy = left.at_vehicle(xv, yv, fv, dfv)
        gx += wx
        gy += wy
        fx = -(gx + params.xi * (x - xt))  # Eq. (21) gradient
        fy = -(gy + params.xi * (y - yt))
        psi = math.atan2(fy, max(fx, 0.0))
        psi = min(max(psi, -psi_max_rad), psi_max_rad, prev + max_turn_rad)
        psi = max(psi, prev - max_turn_rad)
        prev = psi
        x += step_m * math.cos(psi)
        y += step_m * math.sin(psi)
        xs[k], ys[k], ps[k] = x, y, psi
    return xs, ys, ps
