r"""ESPP path fit (paper Sec. IV-D; Eq. 10, 12, 15-18, Algorithm 2 lines 1-6).

Steps 5-6 of the pipeline in :mod:`espp_traffic.planning.espp`:

5. Intersection point (:func:`intersection_point`): the line from
   :math:`P_{bp}` at the ego's heading meets the line through :math:`P_{sp}`
   parallel to the road. The heading is taken at least
   ``min_entry_angle_rad`` downwards (parallel lines never meet) and
   :math:`x_{ip}` is kept within ``max_ip_fraction`` of the way to
   :math:`x_{sp}`.
6. Hybrid waypoints and fit (Algorithm 2, Eq. 15-18): APF waypoints before the
   breach, ``n_b2i`` points on :math:`P_{bp}\to P_{ip}`, ``n_i2s`` on
   :math:`P_{ip}\to P_{sp}`, and :math:`P_{sp}` (:func:`hybrid_waypoints`), in
   the vehicle frame of Eq. (12) (:func:`to_vehicle_frame`); weighted least
   squares with :math:`W = \operatorname{diag}(w)` multiplying both sides
   (Eq. 16), hence the Hessian :math:`H = X^T W^T W X`,
   :math:`f = -X^T W^T W F` (the paper's Eq. 18 writes :math:`X^T W X`, which
   is the same with :math:`W` read as the squared weights); the
   box-constrained QP of Eq. (18) solved by OSQP (:class:`ClothoidQP`). The
   fitted cubic of Eq. (10) is an :class:`EsppPath`.

Bounds of Eq. (18a) used here (:func:`coefficient_bounds`):
:math:`|c_0| \le e_y`, :math:`|c_1| \le e_\psi` (Table I),
:math:`|2 c_2| \le \min(1/R_{min}, \mu g / V^2)` (the physical curvature
reading: the turning circle and the friction limit at the current speed,
instead of the dimensionally odd :math:`\omega_{max}^2/(2\upsilon g)`), and
:math:`|6 c_3| \le \dot\kappa_{max} = \dot\delta_{max} / (l \, V)`, the
curvature rate per metre reachable at the steering actuator's rate limit
:math:`\dot\delta_{max}` (``VehicleParams.max_steer_rate_radps``) on wheelbase
:math:`l` (the paper gives no value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from espp_traffic.planning.params import EsppParams
from espp_traffic.vehicle.params import G_MPS2, VehicleParams

__all__ = [
    "ClothoidQP",
    "EsppPath",
    "PathFit",
    "coefficient_bounds",
    "hybrid_waypoints",
    "intersection_point",
    "to_vehicle_frame",
]


def to_vehicle_frame(
    x_m: np.ndarray | float, y_m: np.ndarray | float, x0_m: float, y0_m: float, psi0_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (12): translate by ``(-X, -Y)``, then rotate by ``phi = -psi``."""
    c, s = math.cos(psi0_rad), math.sin(psi0_rad)
    dx = np.asarray(x_m, dtype=float) - x0_m
    dy = np.asarray(y_m, dtype=float) - y0_m
    return c * dx + s * dy, -s * dx + c * dy  # Eq. (12)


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
