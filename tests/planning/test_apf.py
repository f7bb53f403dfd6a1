"""APF terms (Eq. 1-8), their gradients, and the waypoints of Eq. (9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from planning_scenes import cutting_in_obstacle

from espp_traffic.planning.apf import (
    EdgeTerm,
    GaussianTerm,
    LaneTerm,
    PotentialField,
    TargetTerm,
    apf_waypoints,
    obstacle_gaussians,
    smooth_references,
    waypoint_step_m,
)
from espp_traffic.planning.params import APFParams
from espp_traffic.types import ObstacleState

P = APFParams()


def _terms() -> dict[str, object]:
    gs = obstacle_gaussians(cutting_in_obstacle(), P, ego_speed_mps=30.0)
    return {
        "lane": LaneTerm((4.0,), P.a_lane, P.zeta_m),
        "lower_edge": EdgeTerm(0.0, +1, P.eta, P.edge_clamp_m),
        "upper_edge": EdgeTerm(8.0, -1, P.eta, P.edge_clamp_m),
        "gauss1": gs[0],
        "gauss2": gs[1],
        "target": TargetTerm(100.0, 2.0, P.target_gain),
        "total": PotentialField(
            [
                LaneTerm((4.0,), P.a_lane, P.zeta_m),
                EdgeTerm(0.0, +1, P.eta, P.edge_clamp_m),
                EdgeTerm(8.0, -1, P.eta, P.edge_clamp_m),
                *gs,
                TargetTerm(100.0, 2.0, P.target_gain),
            ]
        ),
    }


@pytest.mark.parametrize("name", list(_terms()))
def test_gradient_matches_central_differences(name: str) -> None:
    term = _terms()[name]
    rng = np.random.default_rng(7)
    h = 1e-6
    # random points on the road, in the clamped zone near and past the edges too
    pts = np.column_stack([rng.uniform(-5, 25, 40), rng.uniform(-1.0, 9.0, 40)])
    for x, y in pts:
        if abs(y - 2.0) < 1e-3 or abs(x - 100.0) < 1e-3:  # kinks of |.| in Eq. (5)
            continue
        if min(abs(y - 0.1), abs(y - 7.9)) < 1e-4:  # clamp junction: C1 but not C2
            continue
        _, gx, gy = term.value_grad(x, y)
        fdx = (term.value_grad(x + h, y)[0] - term.value_grad(x - h, y)[0]) / (2 * h)
        fdy = (term.value_grad(x, y + h)[0] - term.value_grad(x, y - h)[0]) / (2 * h)
        scale = max(1.0, abs(gx), abs(gy))
        assert gx == pytest.approx(fdx, abs=1e-5 * scale)
        assert gy == pytest.approx(fdy, abs=1e-5 * scale)


def test_lane_and_edge_values_match_the_printed_formulas() -> None:
    u, _, _ = LaneTerm((4.0,), 20.0, 1.0).value_grad(0.0, 3.0)
    assert u == pytest.approx(20.0 * math.exp(-0.5))  # Eq. (1)
    u, _, _ = EdgeTerm(0.0, +1, 3.0, 0.1).value_grad(0.0, 2.0)
    assert u == pytest.approx(0.5 * 3.0 / 4.0)  # Eq. (2)
    g = GaussianTerm(0.0, 0.0, 2.0, 0.5, 150.0 / (2 * math.pi * 1.0))
    assert g.value_grad(0.0, 0.0)[0] == pytest.approx(150.0 / (2 * math.pi))  # Eq. (3) peak


def test_edge_field_is_continuous_and_keeps_pushing_past_the_edge() -> None:
    e = EdgeTerm(0.0, +1, 3.0, 0.1)
    below, above = e.value_grad(0.0, 0.1 - 1e-9), e.value_grad(0.0, 0.1 + 1e-9)
    assert below[0] == pytest.approx(above[0], rel=1e-6)
    assert below[2] == pytest.approx(above[2], rel=1e-6)
    for y in (0.05, 0.0, -0.5):  # on and past the edge: force points back onto the road
        assert -e.value_grad(0.0, y)[2] > 0.0
    up = EdgeTerm(8.0, -1, 3.0, 0.1)
    assert -up.value_grad(0.0, 8.3)[2] < 0.0


def test_fields_point_away_from_edges_and_obstacles() -> None:
    lower = EdgeTerm(0.0, +1, P.eta, P.edge_clamp_m)
    upper = EdgeTerm(8.0, -1, P.eta, P.edge_clamp_m)
    assert -lower.value_grad(0, 1.0)[2] > 0 and -upper.value_grad(0, 7.0)[2] < 0
    lane = LaneTerm((4.0,), P.a_lane, P.zeta_m)
    assert -lane.value_grad(0, 3.5)[2] < 0 and -lane.value_grad(0, 4.5)[2] > 0
    g = GaussianTerm(10.0, 2.0, 1.2, 0.4, 20.0)
    fx, fy = -g.value_grad(8.0, 1.8)[1], -g.value_grad(8.0, 1.8)[2]
    assert fx < 0 and fy < 0  # behind and right of it: pushed back and right
    target = TargetTerm(100.0, 2.0, 0.01)
    assert -target.value_grad(0.0, 1.0)[1] == pytest.approx(0.01)
    assert -target.value_grad(0.0, 1.0)[2] == pytest.approx(0.01)


def test_conventional_field_is_one_gaussian_on_the_obstacle() -> None:
    o = cutting_in_obstacle()
    (g,) = obstacle_gaussians(o, P, ego_speed_mps=30.0, adaptive=False)
    assert (g.s_m, g.d_m) == (o.x_m, o.y_m)
    assert g.sigma_s_m == pytest.approx(0.25 * o.length_m)
    assert g.sigma_d_m == pytest.approx(0.25 * o.width_m)
    assert g.amplitude == pytest.approx(P.a_obs / (2 * math.pi * g.sigma_s_m * g.sigma_d_m))


def test_adaptive_gaussian_follows_relative_motion_by_hand() -> None:
    o = ObstacleState("o", 20.0, 6.0, 0.0, 32.0, -7.0, 4.8, 1.6, lat_speed_mps=-2.0)
    g1, g2 = obstacle_gaussians(o, P, ego_speed_mps=30.0)
    # over T_h = 1 s: obstacle 32 - 3.5 = 28.5 m, ego 30 m -> 1.5 m towards the ego
    assert g2.s_m == pytest.approx(20.0 - 1.5)
    assert g2.d_m == pytest.approx(4.0)
    assert g2.sigma_s_m == pytest.approx(1.2 + 0.5 * 7.0)
    assert g2.sigma_d_m == pytest.approx(0.4 + 0.5 * 2.0)
    assert g1.amplitude * (2 * math.pi * g1.sigma_s_m * g1.sigma_d_m) == pytest.approx(75.0)
    stopping = ObstacleState("o", 20.0, 6.0, 0.0, 3.0, -6.0, 4.8, 1.6)
    _, g2s = obstacle_gaussians(stopping, P, ego_speed_mps=0.0)
    assert g2s.s_m == pytest.approx(20.0 + 9.0 / 12.0)  # stops after v^2 / (2a)


def test_braking_cutting_in_obstacle_grows_its_field_where_it_moves() -> None:
    cruising = ObstacleState("o", 20.0, 6.0, 0.0, 30.0, 0.0, 4.8, 1.6)
    cutting = ObstacleState("o", 20.0, 6.0, -0.066, 30.0, -7.0, 4.8, 1.6, lat_speed_mps=-2.0)

    def field(o: ObstacleState) -> PotentialField:
        return PotentialField(obstacle_gaussians(o, P, ego_speed_mps=30.0))

    f0, f1 = field(cruising), field(cutting)
    # towards the lane it enters (y < 6) and towards the ego it brakes onto (x < 20)
    for x, y in [(20.0, 4.0), (17.0, 5.0), (14.0, 4.5)]:
        assert f1.value(x, y) > 2.0 * f0.value(x, y)
    # and the field is larger on its moving side than at the mirror point
    assert f1.value(20.0, 4.5) > f1.value(20.0, 7.5)


def test_eq9_waypoints_in_a_uniform_field_are_a_straight_line() -> None:
    # U = -(a x + b y) gives F = (a, b): every step at atan2(b, a)
    class Uniform:
        def value_grad(self, x: float, y: float) -> tuple[float, float, float]:
            return -(2.0 * x - 0.5 * y), -2.0, 0.5

    wp = apf_waypoints(PotentialField([Uniform()]), 1.0, 3.0, 5, 0.3, 0.4)
    ang = math.atan2(-0.5, 2.0)
    k = np.arange(1, 6)
    np.testing.assert_allclose(wp.x_m, 1.0 + 0.3 * k * math.cos(ang))
    np.testing.assert_allclose(wp.y_m, 3.0 + 0.3 * k * math.sin(ang))  # typo fixed: Y + L sin
    assert wp.psi_ref0_rad == pytest.approx(ang)
    np.testing.assert_allclose(wp.psi_rad, ang)


def test_eq9_each_waypoint_starts_from_the_previous_one() -> None:
    # F = (1, -y): heading depends on the current waypoint's y
    class Valley:
        def value_grad(self, x: float, y: float) -> tuple[float, float, float]:
            return -x + 0.5 * y * y, -1.0, y

    wp = apf_waypoints(PotentialField([Valley()]), 0.0, 0.2, 3, 0.5, 1.5)
    x, y = 0.0, 0.2
    for k in range(3):
        psi = math.atan2(-y, 1.0)
        x, y = x + 0.5 * math.cos(psi), y + 0.5 * math.sin(psi)
        assert (wp.x_m[k], wp.y_m[k]) == pytest.approx((x, y))


def test_eq9_clips_steep_and_backward_headings() -> None:
    class Back:
        def value_grad(self, x: float, y: float) -> tuple[float, float, float]:
            return 0.0, 1.0, 1.0  # F = (-1, -1): backwards and right

    wp = apf_waypoints(PotentialField([Back()]), 0.0, 0.0, 3, 0.3, 0.4)
    assert wp.psi_ref0_rad == pytest.approx(-0.75 * math.pi)
    np.testing.assert_allclose(wp.psi_rad, -0.4)
    assert np.all(np.diff(np.concatenate(([0.0], wp.x_m))) > 0)


def test_waypoint_step_has_a_floor() -> None:
    assert waypoint_step_m(30.0, 0.01, 0.05) == pytest.approx(0.3)  # Table I, L = 0.3
    assert waypoint_step_m(1.0, 0.01, 0.05) == pytest.approx(0.05)


def test_smooth_references_reproduce_a_quadratic_and_respect_the_budget() -> None:
    x = np.linspace(0.3, 6.0, 20)
    y = 1.0 + 0.01 * x - 0.002 * x**2
    y_ref, psi_ref = smooth_references(
        0.0, 1.0, x, y, speed_mps=30.0, t_s=0.01, lat_speed_max_mps=20.0
    )
    np.testing.assert_allclose(y_ref, y, atol=1e-10)
    np.testing.assert_allclose(psi_ref, np.arctan(0.01 - 0.004 * x), atol=1e-10)
    # a zigzag around y = 1 averages out
    zig = 1.0 + 0.06 * (-1.0) ** np.arange(20)
    y_ref, _ = smooth_references(0.0, 1.0, x, zig, speed_mps=30.0, t_s=0.01, lat_speed_max_mps=2.0)
    assert np.max(np.abs(y_ref - 1.0)) < 0.03
    # a 1 m jump is limited to v_lat t_k and the heading to atan(v_lat / V)
    y_ref, psi_ref = smooth_references(
        0.0, 1.0, x, np.full(20, 0.0), speed_mps=30.0, t_s=0.01, lat_speed_max_mps=2.0
    )
    np.testing.assert_allclose(1.0 - y_ref, np.minimum(0.02 * np.arange(1, 21), 1.0 - y_ref))
    assert np.all(1.0 - y_ref <= 0.02 * np.arange(1, 21) + 1e-12)
    assert np.all(np.abs(psi_ref) <= math.atan2(2.0, 30.0) + 1e-12)
