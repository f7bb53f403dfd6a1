r"""Clothoid-based emergency-stopping path (paper Sec. IV-C, IV-D; Eq. 10-21).

Pipeline, once the trigger (:mod:`espp_traffic.planning.trigger`) fires:

1. Breach point :math:`P_{bp}` (:func:`breach_point`): where the APF waypoints
   cross the lower road boundary ``Y_l``, linearly interpolated. If they do
   not cross it (Table I's edge field keeps them off the edge, see the
   trigger module), :math:`P_{bp}` is the point of ``Y_l`` level with the last
   waypoint: the far end of the APF horizon, the first place the path may
   leave the road.
2. Obstacle motion sector (Eq. 13, :func:`obstacle_sector`): apex at the
   obstacle's centre, radius :math:`R = N_p V_{obs} T_s`, central angle
   :math:`\alpha = 2\Delta\psi_{o,max}` centred on its heading; area
   :math:`S_2 = \alpha R^2 / 2`.
3. Regions (the paper's figure is missing; defined here, :func:`classify_regions`),
   on the shoulder band below ``Y_l``: ``S2`` the sector itself; ``S3`` the
   rest of the sector's shadow, the points whose ``x`` lies within the
   sector's ``x`` extent (between the sector and the shoulder band, where a
   stop would need a tortuous curve past the obstacle); ``S1`` the band beyond
   the farthest shadow; ``S4`` the rest, the band nearer the breach. The
   dividing points :math:`P_{dp}^{1..3}` are the shadow's ends on ``Y_l``
   and the sector's lowest point. Only obstacles with :math:`\psi_o \le 0`
   (moving towards the shoulder side) define regions; for :math:`\psi_o > 0`
   the paper drops (13a)/(13b).
4. Stop point, Algorithm 1 (:func:`select_stop_point`): a grid over
   :math:`x \in [x_{bp}, x_{bp} + D_{brake}]` and the shoulder band that keeps
   the whole vehicle (width :math:`l_w`) inside it with a margin :math:`m`
   (``stop_margin_m``, for the tracking error),
   :math:`y \in [Y_{esl} + l_w/2 + m, Y_l - l_w/2 - m]`; maximise the Manhattan
   distance to :math:`P_{bp}` (Eq. 14) subject to (14a)
   :math:`-\psi_{ESPP} < \operatorname{atan2}(y - y_{bp}, x - x_{bp}) < 0` and
   (14b): in ``S1`` if :math:`L_{ESPP} \ge D_{brake}`, in ``S4`` otherwise,
   with :math:`L_{ESPP}` the polyline length ego :math:`\to P_{bp} \to P_{sp}`.
   If no candidate satisfies (14b) the search is repeated without it (but
   still outside every ``S2``), status ``"relaxed"``.
5. Intersection point (:func:`intersection_point`): the line from
   :math:`P_{bp}` at the ego's heading meets the line through :math:`P_{sp}`
   parallel to the road. The heading is taken at least
   ``min_entry_angle_rad`` downwards (parallel lines never meet) and
   :math:`x_{ip}` is kept within ``max_ip_fraction`` of the way to
   :math:`x_{sp}`.
6. Hybrid waypoints and fit (Algorithm 2, Eq. 15-18): APF waypoints before the
   breach, ``n_b2i`` points on :math:`P_{bp}\to P_{ip}`, ``n_i2s`` on
   :math:`P_{ip}\to P_{sp}`, and :math:`P_{sp}`, in the vehicle frame of
   Eq. (12); weighted least squares with :math:`W = \operatorname{diag}(w)`
   multiplying both sides (Eq. 16), hence the Hessian
   :math:`H = X^T W^T W X`, :math:`f = -X^T W^T W F` (the paper's Eq. 18
   writes :math:`X^T W X`, which is the same with :math:`W` read as the
   squared weights); the box-constrained QP of Eq. (18) solved by OSQP.
7. ESPP field (Eq. 19-21) and its gradient-descent waypoints
   (:func:`espp_waypoints`).

Bounds of Eq. (18a) used here: :math:`|c_0| \le e_y`, :math:`|c_1| \le e_\psi`
(Table I), :math:`|2 c_2| \le \min(1/R_{min}, \mu g / V^2)` (the physical
curvature reading: the turning circle and the friction limit at the current
speed, instead of the dimensionally odd :math:`\omega_{max}^2/(2\upsilon g)`),
and :math:`|6 c_3| \le \dot\kappa_{max} = \dot\delta_{max} / (l \, V)`, the
curvature rate per metre reachable at the steering actuator's rate limit
:math:`\dot\delta_{max}` (``VehicleParams.max_steer_rate_radps``) on wheelbase
:math:`l` (the paper gives no value).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from espp_traffic.planning.apf import FieldTerm, PotentialField
from espp_traffic.planning.params import EsppParams
from espp_traffic.types import ObstacleState
from espp_traffic.vehicle.params import G_MPS2, VehicleParams

__all__ = [
    "REGION_S1",
    "REGION_S2",
    "REGION_S3",
    "REGION_S4",
    "ClothoidQP",
    "EsppPath",
    "EsppWallTerm",
    "PathFit",
    "Sector",
    "StopPointResult",
    "breach_point",
    "classify_regions",
    "coefficient_bounds",
    "espp_waypoints",
    "hybrid_waypoints",
    "intersection_point",
    "obstacle_sector",
    "select_stop_point",
    "stop_band_m",
    "to_vehicle_frame",
]

REGION_S1, REGION_S2, REGION_S3, REGION_S4 = 1, 2, 3, 4


# --------------------------------------------------------------------------- frames
def to_vehicle_frame(
    x_m: np.ndarray | float, y_m: np.ndarray | float, x0_m: float, y0_m: float, psi0_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (12): translate by ``(-X, -Y)``, then rotate by ``phi = -psi``."""
    c, s = math.cos(psi0_rad), math.sin(psi0_rad)
    dx = np.asarray(x_m, dtype=float) - x0_m
    dy = np.asarray(y_m, dtype=float) - y0_m
    return c * dx + s * dy, -s * dx + c * dy  # Eq. (12)


# --------------------------------------------------------------------------- breach
def breach_point(
    waypoints_x_m: np.ndarray, waypoints_y_m: np.ndarray, y_edge_m: float
) -> tuple[tuple[float, float], int]:
    """``P_bp`` and the number of APF waypoints before it (see the module docstring)."""
    below = np.nonzero(waypoints_y_m <= y_edge_m)[0]
    if below.size:
        k = int(below[0])
        if k == 0:
            return (float(waypoints_x_m[0]), y_edge_m), 0
        xa, ya = waypoints_x_m[k - 1], waypoints_y_m[k - 1]
        xb, yb = waypoints_x_m[k], waypoints_y_m[k]
        t = (ya - y_edge_m) / (ya - yb) if ya != yb else 0.0
        return (float(xa + t * (xb - xa)), y_edge_m), k
    return (float(waypoints_x_m[-1]), y_edge_m), len(waypoints_x_m)


# --------------------------------------------------------------------------- regions
@dataclass(frozen=True, slots=True)
class Sector:
    """Circular sector of an obstacle's predicted motion (Eq. 13)."""

    x_m: float
    y_m: float
    heading_rad: float
    half_angle_rad: float
    radius_m: float

    @property
    def area_m2(self) -> float:
        """``S2 = alpha R^2 / 2`` with ``alpha = 2 dpsi_max``, Eq. (13)."""
        return 0.5 * (2.0 * self.half_angle_rad) * self.radius_m**2

    def contains(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        dx = np.asarray(x_m, dtype=float) - self.x_m
        dy = np.asarray(y_m, dtype=float) - self.y_m
        r = np.hypot(dx, dy)
        ang = np.arctan2(dy, dx) - self.heading_rad
        ang = (ang + np.pi) % (2.0 * np.pi) - np.pi
        return (r <= self.radius_m) & ((np.abs(ang) <= self.half_angle_rad) | (r == 0.0))

    def x_extent_m(self) -> tuple[float, float]:
        """``x`` range covered by the sector (apex, arc and edge rays)."""
        a0 = self.heading_rad - self.half_angle_rad
        a1 = self.heading_rad + self.half_angle_rad
        angles = [a0, a1]
        for k in range(-2, 3):  # arc extremes of cos at multiples of pi
            a = k * math.pi
            if a0 <= a <= a1:
                angles.append(a)
        xs = [self.x_m] + [self.x_m + self.radius_m * math.cos(a) for a in angles]
        return min(xs), max(xs)


def obstacle_sector(
    obstacle: ObstacleState, *, n_p: int, t_s: float, dpsi_max_rad: float
) -> Sector:
    """Eq. (13): ``R = N_p V_obs T_s``, ``alpha = 2 dpsi_max`` about the obstacle's heading."""
    radius = n_p * obstacle.speed_mps * t_s  # Eq. (13)
    return Sector(obstacle.x_m, obstacle.y_m, obstacle.heading_rad, dpsi_max_rad, radius)


def classify_regions(x_m: np.ndarray, y_m: np.ndarray, sectors: Sequence[Sector]) -> np.ndarray:
    """Region code (``REGION_S1..S4``) of each point; see the module docstring.

    ``sectors`` are those that define regions (obstacles with ``psi_o <= 0``);
    with none, every point is ``S1``.
    """
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    out = np.full(np.broadcast(x, y).shape, REGION_S1, dtype=int)
    if not sectors:
        return out
    in_s2 = np.zeros(out.shape, dtype=bool)
    in_shadow = np.zeros(out.shape, dtype=bool)
    far = -math.inf
    for sec in sectors:
        lo, hi = sec.x_extent_m()
        far = max(far, hi)
        in_s2 |= sec.contains(x, y)
        in_shadow |= (x >= lo) & (x <= hi)
    out[:] = REGION_S4
    out[x > far] = REGION_S1
    out[in_shadow] = REGION_S3
    out[in_s2] = REGION_S2
    return out


# --------------------------------------------------------------------------- stop point
@dataclass(frozen=True, slots=True)
class StopPointResult:
    """Outcome of Algorithm 1; ``point`` is ``None`` unless ``status`` is ``ok``/``relaxed``."""

    status: str
    point: tuple[float, float] | None
    region: int
    manhattan_m: float


def stop_band_m(
    y_lower_m: float, y_esl_m: float, width_m: float, margin_m: float = 0.0
) -> tuple[float, float]:
    """Centre-of-gravity band keeping the whole vehicle, plus ``margin_m``, on the shoulder."""
    half = 0.5 * width_m + margin_m
    return y_esl_m + half, y_lower_m - half


def select_stop_point(
    *,
    ego_xy_m: tuple[float, float],
    p_bp: tuple[float, float],
    d_brake_m: float,
    y_lower_m: float,
    y_esl_m: float,
    vehicle_width_m: float,
    sectors: Sequence[Sector],
    params: EsppParams,
) -> StopPointResult:
    """Algorithm 1 / Eq. (14) on a ``stop_grid_nx`` x ``stop_grid_ny`` grid."""
    y_lo, y_hi = stop_band_m(y_lower_m, y_esl_m, vehicle_width_m, params.stop_margin_m)
    if y_hi < y_lo:
        return StopPointResult("no_shoulder", None, 0, 0.0)
    xbp, ybp = p_bp
    xs = np.linspace(xbp, xbp + max(d_brake_m, 1e-3), params.stop_grid_nx)
    ys = np.linspace(y_lo, y_hi, params.stop_grid_ny)
    mesh_x, mesh_y = np.meshgrid(xs, ys, indexing="ij")
    gx, gy = mesh_x.ravel(), mesh_y.ravel()
    ang = np.arctan2(gy - ybp, gx - xbp)
    ok_a = (gx > xbp) & (ang < 0.0) & (ang > -params.espp_max_heading_rad)  # (14a)
    region = classify_regions(gx, gy, sectors)
    l_espp = math.hypot(xbp - ego_xy_m[0], ybp - ego_xy_m[1]) + np.hypot(gx - xbp, gy - ybp)
    long_enough = l_espp >= d_brake_m
    ok_b = np.where(long_enough, region == REGION_S1, region == REGION_S4)  # (14b)
    manhattan = np.abs(gx - xbp) + np.abs(gy - ybp)  # Eq. (14)
    for status, mask in (("ok", ok_a & ok_b), ("relaxed", ok_a & (region != REGION_S2))):
        if mask.any():
            score = np.where(mask, manhattan, -np.inf)
            i = int(np.argmax(score))
            return StopPointResult(
                status, (float(gx[i]), float(gy[i])), int(region[i]), float(manhattan[i])
            )
    return StopPointResult("infeasible", None, 0, 0.0)


def intersection_point(
    p_bp: tuple[float, float], p_sp: tuple[float, float], ego_heading_rad: float, params: EsppParams
) -> tuple[float, float]:
    """``P_ip`` (see the module docstring, step 5)."""
    xbp, ybp = p_bp
    xsp, ysp = p_sp
    angle = min(ego_heading_rad, -params.min_entry_angle_rad)
    x_ip = xbp + (ysp - ybp) / math.tan(angle)
    x_ip = min(max(x_ip, xbp), xbp + params.max_ip_fraction * (xsp - xbp))
    return float(x_ip), float(ysp)


def hybrid_waypoints(
    apf_x_m: np.ndarray,
    apf_y_m: np.ndarray,
    p_bp: tuple[float, float],
    p_ip: tuple[float, float],
    p_sp: tuple[float, float],
    params: EsppParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (15) rows in the frame given: APF points, ``P_bp -> P_ip``, ``P_ip -> P_sp``, ``P_sp``.

    Returns ``x``, ``y`` and the diagonal of ``W`` (Eq. 16).
    """
    t1 = np.linspace(0.0, 1.0, params.n_b2i, endpoint=False)
    t2 = np.linspace(0.0, 1.0, params.n_i2s, endpoint=False)
    x = np.concatenate(
        [
            apf_x_m,
            p_bp[0] + t1 * (p_ip[0] - p_bp[0]),
            p_ip[0] + t2 * (p_sp[0] - p_ip[0]),
            [p_sp[0]],
        ]
    )
    y = np.concatenate(
        [
            apf_y_m,
            p_bp[1] + t1 * (p_ip[1] - p_bp[1]),
            p_ip[1] + t2 * (p_sp[1] - p_ip[1]),
            [p_sp[1]],
        ]
    )
    w = np.concatenate(
        [
            np.full(len(apf_x_m), params.w_apf),
            np.full(params.n_b2i + params.n_i2s, params.w_line),
            [params.w_sp],
        ]
    )
    return x, y, w


# --------------------------------------------------------------------------- QP
def coefficient_bounds(
    speed_mps: float, mu: float, vehicle: VehicleParams, params: EsppParams
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (18a) box ``c_min <= c <= c_max`` (the reading in the module docstring)."""
    v = max(speed_mps, 1.0)
    kappa_max = min(1.0 / vehicle.r_min_m, mu * G_MPS2 / (v * v))
    kappa_rate_max = vehicle.max_steer_rate_radps / (vehicle.wheelbase_m * v)
    hi = np.array([params.e_y_m, params.e_psi_rad, 0.5 * kappa_max, kappa_rate_max / 6.0])
    return -hi, hi


@dataclass(frozen=True, slots=True)
class PathFit:
    """Outcome of the Eq. (18) QP: OSQP status, ``ok``, coefficients ``c0..c3``."""

    status: str
    ok: bool
    coeffs: np.ndarray
    iterations: int


class ClothoidQP:
    r"""Eq. (18) with OSQP, set up once and updated by values each call.

    The unknowns are scaled, :math:`a_i = c_i \ell^i` with :math:`\ell` the
    largest :math:`|x|`, so that the columns :math:`1, u, u^2, u^3`
    (:math:`u = x/\ell`) are of one size and the solver's tolerances mean the
    same for every coefficient.
    """

    def __init__(self, *, eps: float = 1e-9, max_iter: int = 20000) -> None:
        self._solver: osqp.OSQP | None = None
        self._eps = eps
        self._max_iter = max_iter
        self._rows, self._cols = np.triu_indices(4)
        # CSC order of a dense upper triangle: column by column.
        order = np.lexsort((self._rows, self._cols))
        self._rows, self._cols = self._rows[order], self._cols[order]

    def solve(
        self, x_m: np.ndarray, y_m: np.ndarray, w: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> PathFit:
        """``min 1/2 c^T H c + f^T c`` s.t. ``lo <= c <= hi``, ``H = X^T W^T W X``."""
        x = np.asarray(x_m, dtype=float)
        scale = max(float(np.max(np.abs(x))) if x.size else 1.0, 1.0)
        u = x / scale
        powers = scale ** np.arange(4)
        xm = np.vander(u, 4, increasing=True)  # Eq. (15) rows, scaled
        wx = w[:, None] * xm  # W X, Eq. (16)
        wf = w * np.asarray(y_m, dtype=float)  # W F
        h = wx.T @ wx  # X^T W^T W X
        f = -(wx.T @ wf)  # -X^T W^T W F
        px = h[self._rows, self._cols]
        l_a, u_a = lo * powers, hi * powers
        if self._solver is None:
            p = sp.csc_matrix((px, (self._rows, self._cols)), shape=(4, 4))
            self._solver = osqp.OSQP()
            self._solver.setup(
                p,
                f,
                sp.identity(4, format="csc"),
                l_a,
                u_a,
                verbose=False,
                polishing=False,  # _refine_active_set polishes exactly; OSQP would print
                eps_abs=self._eps,
                eps_rel=self._eps,
                max_iter=self._max_iter,
            )
        else:
            self._solver.update(Px=px, q=f, l=l_a, u=u_a)
        res = self._solver.solve(raise_error=False)
        status = str(res.info.status)
        ok = res.info.status_val in (
            osqp.SolverStatus.OSQP_SOLVED,
            osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        )
        if not ok:
            return PathFit(status, False, np.full(4, np.nan), int(res.info.iter))
        a = _refine_active_set(h, f, l_a, u_a, np.asarray(res.x, dtype=float))
        coeffs = np.clip(a / powers, lo, hi)
        return PathFit(status, True, coeffs, int(res.info.iter))


def _refine_active_set(
    h: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Polish OSQP's answer exactly on its active set (4 unknowns: a direct solve).

    The bounds OSQP's answer touches are held, the free coefficients solve
    ``H_ff a_f = -(f_f + H_fb a_b)``; the result is kept only if it satisfies
    the KKT conditions (inside the box, multipliers of the held bounds of the
    right sign), otherwise OSQP's own answer stands.
    """
    span = np.maximum(hi - lo, 1e-12)
    at_lo = a - lo <= 1e-6 * span
    at_hi = hi - a <= 1e-6 * span
    held = at_lo | at_hi
    x = np.where(at_lo, lo, np.where(at_hi, hi, a))
    free = ~held
    if free.any():
        hff = h[np.ix_(free, free)]
        rhs = -(f[free] + h[np.ix_(free, held)] @ x[held])
        try:
            x[free] = np.linalg.solve(hff, rhs)
        except np.linalg.LinAlgError:
            return a
    grad = h @ x + f
    tol = 1e-9 * max(1.0, float(np.max(np.abs(f))))
    kkt = (
        np.all(x >= lo - 1e-12 * span)
        and np.all(x <= hi + 1e-12 * span)
        and np.all(grad[at_lo] >= -tol)
        and np.all(grad[at_hi] <= tol)
    )
    return x if kkt else a


@dataclass(frozen=True, slots=True)
class EsppPath:
    r"""The fitted curve ``f_c(r) = c0 + c1 r + c2 r^2 + c3 r^3`` (Eq. 10).

    Held in the vehicle frame of the pose ``(x0, y0, psi0)`` at which it was
    computed; ``x_sp_m`` is the stop point's vehicle-frame ``x``. ``y_floor_m``
    (vehicle frame) floors the curve: a cubic fitted to "descend, then run
    level" undershoots between :math:`P_{ip}` and :math:`P_{sp}` (by 0.4 m in
    the paper's scene at 30 m/s), which would lead the vehicle off the
    pavement; the planner sets the floor to the lower edge of the stop band,
    so that :func:`f` is :math:`\max(f_c(r), y_{floor})` (and ``df`` is 0
    where the floor holds).
    """

    x0_m: float
    y0_m: float
    psi0_rad: float
    coeffs: tuple[float, float, float, float]
    x_sp_m: float
    stop_point: tuple[float, float]
    y_floor_m: float = -math.inf
    _cos: float = field(init=False, repr=False, compare=False)
    _sin: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_cos", math.cos(self.psi0_rad))
        object.__setattr__(self, "_sin", math.sin(self.psi0_rad))

    def poly(self, r: float) -> float:
        """``f_c(r)`` of Eq. (10) without the floor."""
        c0, c1, c2, c3 = self.coeffs
        return c0 + r * (c1 + r * (c2 + r * c3))  # Eq. (10)

    def f(self, r: float) -> float:
        return max(self.poly(r), self.y_floor_m)

    def df(self, r: float) -> float:
        if self.poly(r) < self.y_floor_m:
            return 0.0
        _, c1, c2, c3 = self.coeffs
        return c1 + r * (2.0 * c2 + 3.0 * r * c3)

    def curvature(self, r: float) -> float:
        """``kappa = 6 c3 r + 2 c2`` as in Eq. (10)."""
        return 6.0 * self.coeffs[3] * r + 2.0 * self.coeffs[2]

    def to_vehicle(self, x_m: float, y_m: float) -> tuple[float, float]:
        c, s = self._cos, self._sin
        dx, dy = x_m - self.x0_m, y_m - self.y0_m
        return c * dx + s * dy, -s * dx + c * dy

    def to_road(self, x_v: float, y_v: float) -> tuple[float, float]:
        c, s = self._cos, self._sin
        return self.x0_m + c * x_v - s * y_v, self.y0_m + s * x_v + c * y_v

    def rotate_grad(self, gx_v: float, gy_v: float) -> tuple[float, float]:
        """Vehicle-frame gradient to the road frame."""
        c, s = self._cos, self._sin
        return c * gx_v - s * gy_v, s * gx_v + c * gy_v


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
