"""ESPP path (Sec. IV-C/D): regions, stop point, QP, ESPP field."""

from __future__ import annotations

import math
from itertools import product

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from espp_traffic.planning.espp import (
    REGION_S1,
    REGION_S2,
    REGION_S3,
    REGION_S4,
    AttractTerm,
    ClothoidQP,
    EsppPath,
    EsppWallTerm,
    Sector,
    breach_point,
    classify_regions,
    coefficient_bounds,
    espp_waypoints,
    hybrid_waypoints,
    intersection_point,
    obstacle_sector,
    select_stop_point,
    stop_band_m,
    to_vehicle_frame,
)
from espp_traffic.planning.params import EsppParams
from espp_traffic.types import ObstacleState

E = EsppParams()


def test_vehicle_frame_is_eq12() -> None:
    x, y = to_vehicle_frame(np.array([11.0]), np.array([2.0]), 10.0, 1.0, math.pi / 2)
    assert (float(x[0]), float(y[0])) == pytest.approx((1.0, -1.0))


def test_breach_point_interpolates_the_crossing() -> None:
    p, k = breach_point(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.1, -0.3]), 0.0)
    assert k == 2 and p == pytest.approx((2.25, 0.0))
    p, k = breach_point(np.array([1.0, 2.0]), np.array([1.0, 0.9]), 0.0)
    assert k == 2 and p == (2.0, 0.0)  # no crossing: level with the last waypoint


def test_sector_area_and_membership() -> None:
    o = ObstacleState("o", 10.0, 2.0, -0.1, 30.0, -7.0, 4.8, 1.6)
    s = obstacle_sector(o, n_p=20, t_s=0.01, dpsi_max_rad=0.3)
    assert s.radius_m == pytest.approx(6.0)
    assert s.area_m2 == pytest.approx(0.5 * 0.6 * 36.0)  # Eq. (13)
    inside = (10.0 + 5.0 * math.cos(-0.1), 2.0 + 5.0 * math.sin(-0.1))
    edge_out = (10.0 + 5.0 * math.cos(-0.45), 2.0 + 5.0 * math.sin(-0.45))
    far = (10.0 + 6.5 * math.cos(-0.1), 2.0 + 6.5 * math.sin(-0.1))
    got = s.contains(
        np.array([inside[0], edge_out[0], far[0], 9.0]),
        np.array([inside[1], edge_out[1], far[1], 2.0]),
    )
    assert got.tolist() == [True, False, False, False]
    lo, hi = s.x_extent_m()
    assert lo == pytest.approx(10.0) and hi == pytest.approx(16.0)


def test_region_membership_on_a_constructed_case() -> None:
    # sector from (10, 1) pointing down-right at -0.5 rad, half-angle 0.3, radius 6:
    # x extent [10, 10 + 6 cos(0.2)]
    s = Sector(10.0, 1.0, -0.5, 0.3, 6.0)
    hi = 10.0 + 6.0 * math.cos(0.2)
    pts = {
        REGION_S2: (10.0 + 5.0 * math.cos(-0.5), 1.0 + 5.0 * math.sin(-0.5)),  # in the sector
        REGION_S3: (12.0, -3.0),  # under the sector, outside it
        REGION_S1: (hi + 1.0, -2.0),  # beyond the shadow
        REGION_S4: (6.0, -2.0),  # nearer the breach
    }
    xs = np.array([p[0] for p in pts.values()])
    ys = np.array([p[1] for p in pts.values()])
    assert classify_regions(xs, ys, [s]).tolist() == list(pts)
    assert classify_regions(xs, ys, []).tolist() == [REGION_S1] * 4


def _brute_force(ego, p_bp, d_brake, band, sectors, n=401, m=81):
    """Independent fine-grid search of Eq. (14) with (14a), (14b) written out per point."""
    best, best_pt = -1.0, None
    for x, y in product(np.linspace(p_bp[0], p_bp[0] + d_brake, n), np.linspace(*band, m)):
        if not x > p_bp[0]:
            continue
        a = math.atan2(y - p_bp[1], x - p_bp[0])
        if not -E.espp_max_heading_rad < a < 0:
            continue
        in_s2 = any(s.contains(np.array([x]), np.array([y]))[0] for s in sectors)
        shadow = any(s.x_extent_m()[0] <= x <= s.x_extent_m()[1] for s in sectors)
        far = max(s.x_extent_m()[1] for s in sectors)
        region = 2 if in_s2 else 3 if shadow else 1 if x > far else 4
        length = math.dist(ego, p_bp) + math.dist(p_bp, (x, y))
        if (length >= d_brake and region != 1) or (length < d_brake and region != 4):
            continue
        score = abs(x - p_bp[0]) + abs(y - p_bp[1])
        if score > best:
            best, best_pt = score, (x, y)
    return best, best_pt


@pytest.mark.parametrize(
    ("d_brake", "sector"),
    [(60.0, Sector(20.0, 1.0, -0.3, 0.3, 6.4)), (15.0, Sector(12.0, 0.5, -0.2, 0.3, 8.0))],
)
def test_stop_point_meets_constraints_and_matches_brute_force(d_brake, sector) -> None:
    ego, p_bp = (0.0, 1.3), (6.0, 0.0)
    band = stop_band_m(0.0, -3.5, 1.6, E.stop_margin_m)
    res = select_stop_point(
        ego_xy_m=ego,
        p_bp=p_bp,
        d_brake_m=d_brake,
        y_lower_m=0.0,
        y_esl_m=-3.5,
        vehicle_width_m=1.6,
        sectors=[sector],
        params=E,
    )
    assert res.status == "ok"
    x, y = res.point
    assert band[0] - 1e-9 <= y <= band[1] + 1e-9
    assert p_bp[0] < x <= p_bp[0] + d_brake + 1e-9
    assert -E.espp_max_heading_rad < math.atan2(y - p_bp[1], x - p_bp[0]) < 0  # (14a)
    region = classify_regions(np.array([x]), np.array([y]), [sector])[0]
    length = math.dist(ego, p_bp) + math.dist(p_bp, (x, y))
    assert region == (REGION_S1 if length >= d_brake else REGION_S4)  # (14b)
    best, _ = _brute_force(ego, p_bp, d_brake, band, [sector])
    grid_step = d_brake / (E.stop_grid_nx - 1) + (band[1] - band[0]) / (E.stop_grid_ny - 1)
    assert best - grid_step - 1e-9 <= res.manhattan_m <= best + 1e-9


def test_stop_point_without_shoulder_room() -> None:
    res = select_stop_point(
        ego_xy_m=(0.0, 1.3),
        p_bp=(6.0, 0.0),
        d_brake_m=50.0,
        y_lower_m=0.0,
        y_esl_m=-1.5,
        vehicle_width_m=1.6,
        sectors=[],
        params=E,
    )
    assert res.status == "no_shoulder" and res.point is None


def test_intersection_point_and_hybrid_rows() -> None:
    p_ip = intersection_point((0.0, 0.0), (100.0, -2.0), -0.1, E)
    assert p_ip == pytest.approx((2.0 / math.tan(0.1), -2.0))
    p_ip = intersection_point((0.0, 0.0), (100.0, -2.0), 0.0, E)  # parallel: capped
    assert p_ip == pytest.approx((50.0, -2.0))
    x, y, w = hybrid_waypoints(
        np.array([1.0]), np.array([0.5]), (2.0, 0.0), (10.0, -2.0), (20.0, -2.0), E
    )
    assert len(x) == 1 + E.n_b2i + E.n_i2s + 1
    assert (x[-1], y[-1], w[-1]) == (20.0, -2.0, E.w_sp)
    assert x[1] == 2.0 and x[1 + E.n_b2i] == 10.0


def test_coefficient_bounds_physical_reading(sedan) -> None:
    lo, hi = coefficient_bounds(30.0, 0.75, sedan, E)
    assert hi[0] == 0.7 and hi[1] == 0.05  # Table I
    assert hi[2] == pytest.approx(0.5 * min(1 / 6.12, 0.75 * 9.81 / 900.0))
    assert hi[3] == pytest.approx(sedan.max_steer_rate_radps / (sedan.wheelbase_m * 30.0) / 6)
    np.testing.assert_array_equal(lo, -hi)
    _, hi_slow = coefficient_bounds(2.0, 0.75, sedan, E)
    assert hi_slow[2] == pytest.approx(0.5 / 6.12)  # turning circle binds at low speed


def test_qp_matches_bounded_least_squares_with_active_bounds() -> None:
    rng = np.random.default_rng(3)
    qp = ClothoidQP()
    active = 0
    for _ in range(25):
        n = int(rng.integers(6, 30))
        x = np.sort(rng.uniform(0.0, rng.uniform(5.0, 120.0), n))
        c_true = rng.normal(size=4) * np.array([0.5, 0.05, 0.005, 1e-4])
        y = np.polyval(c_true[::-1], x) + rng.normal(scale=0.3, size=n)
        w = rng.uniform(0.5, 10.0, n)
        hi = np.abs(c_true) * rng.uniform(0.2, 1.5, 4) + 1e-6
        lo = -hi
        fit = qp.solve(x, y, w, lo, hi)
        assert fit.ok, fit.status
        # independent check: scipy's trust-region bounded least squares on
        # ||W X c - W F|| (columns scaled by powers of max|x| for conditioning)
        d = max(x.max(), 1.0) ** np.arange(4)
        a_mat = w[:, None] * np.vander(x, 4, increasing=True) / d
        ref = lsq_linear(a_mat, w * y, bounds=(lo * d, hi * d), method="trf", tol=1e-15)
        ref_c = ref.x / d
        assert np.max(np.abs(fit.coeffs - ref_c)) <= 1e-6
        assert np.all(fit.coeffs >= lo) and np.all(fit.coeffs <= hi)
        active += int(np.sum(np.isclose(ref_c, lo) | np.isclose(ref_c, hi)))
    assert active > 10  # the test exercised active bounds


def _path() -> EsppPath:
    return EsppPath(5.0, 1.0, 0.05, (0.0, -0.02, -0.002, 1e-5), 80.0, (85.0, -2.0))


@pytest.mark.parametrize("side", [+1, -1])
def test_wall_gradient_matches_central_differences(side: int) -> None:
    term = EsppWallTerm(_path(), side, E.a_e, E.b_w_per_m, E.corridor_half_width_m)
    rng = np.random.default_rng(11)
    h = 1e-6
    for x, y in np.column_stack([rng.uniform(5, 60, 30), rng.uniform(-4, 2, 30)]):
        _, gx, gy = term.value_grad(x, y)
        fdx = (term.value_grad(x + h, y)[0] - term.value_grad(x - h, y)[0]) / (2 * h)
        fdy = (term.value_grad(x, y + h)[0] - term.value_grad(x, y - h)[0]) / (2 * h)
        assert gx == pytest.approx(fdx, rel=1e-5, abs=1e-6)
        assert gy == pytest.approx(fdy, rel=1e-5, abs=1e-6)
    a = AttractTerm(3.0, -1.0, 0.2)
    assert a.value_grad(4.0, 1.0) == pytest.approx((0.5 * 0.2 * 5.0, 0.2, 0.4))


def test_corridor_minimum_lies_on_the_curve() -> None:
    path = EsppPath(0.0, 0.0, 0.0, (-1.0, 0.0, 0.0, 0.0), 50.0, (50.0, -1.0))
    walls = [EsppWallTerm(path, s, E.a_e, E.b_w_per_m, E.corridor_half_width_m) for s in (1, -1)]
    ys = np.linspace(-1.45, -0.55, 181)
    u = [sum(w.value_grad(10.0, y)[0] for w in walls) for y in ys]
    assert ys[int(np.argmin(u))] == pytest.approx(-1.0, abs=0.01)
    # outside the corridor the walls rise and push back towards the curve
    assert sum(w.value_grad(10.0, -2.0)[0] for w in walls) > 2 * max(u)
    assert -sum(w.value_grad(10.0, -2.0)[2] for w in walls) > 0
    assert -sum(w.value_grad(10.0, 0.0)[2] for w in walls) < 0


def test_espp_waypoints_follow_the_curve() -> None:
    path = EsppPath(0.0, 0.0, 0.0, (0.0, -0.03, 0.0, 0.0), 100.0, (100.0, -3.0))
    xs, ys, _ = espp_waypoints(
        [], path, 0.0, 0.0, n=200, step_m=0.3, psi_max_rad=0.4, lookahead_m=6.0, params=E
    )
    np.testing.assert_allclose(ys, -0.03 * xs, atol=0.1)  # zigzag of +-L sin(psi_max)/2
    # started 0.4 m above the curve, the waypoints converge onto it
    xs, ys, _ = espp_waypoints(
        [], path, 0.0, 0.4, n=200, step_m=0.3, psi_max_rad=0.4, lookahead_m=6.0, params=E
    )
    assert abs(ys[-1] + 0.03 * xs[-1]) < 0.1


def test_path_floor_keeps_the_curve_on_the_shoulder() -> None:
    p = EsppPath(0.0, 0.0, 0.0, (0.0, 0.0, -0.01, 0.0), 50.0, (50.0, -3.0), y_floor_m=-2.0)
    assert p.poly(20.0) == pytest.approx(-4.0)
    assert p.f(20.0) == -2.0 and p.df(20.0) == 0.0
    assert p.f(5.0) == pytest.approx(-0.25) and p.df(5.0) == pytest.approx(-0.1)
    assert p.curvature(3.0) == pytest.approx(-0.02)
