import math

import pytest

from espp_traffic.cutin import CutinProfile


def profile(**kw):
    base = dict(
        x0_m=10.0,
        y0_m=6.0,
        y_target_m=2.0,
        speed0_mps=32.0,
        peak_lat_speed_mps=2.0,
        decel_mps2=7.0,
        width_m=1.6,
        y_lane_edge_m=4.0,
    )
    base.update(kw)
    return CutinProfile.build(**base)


def test_lateral_displacement_and_peak_speed():
    p = profile()
    t_man = p.duration_s
    assert t_man == pytest.approx(math.pi * 4.0 / (2 * 2.0))
    assert p.lateral(t_man)[0] == pytest.approx(2.0)
    assert p.lateral(t_man / 2)[1] == pytest.approx(-2.0)
    # numerical integral of the lateral speed equals the displacement
    n = 20000
    integral = sum(p.lateral((i + 0.5) * t_man / n)[1] for i in range(n)) * t_man / n
    assert integral == pytest.approx(-4.0, rel=1e-6)


def test_braking_starts_at_intrusion_and_stops_at_closed_form_distance():
    p = profile()
    # near (right) side reaches y = 4 when the centre is at 4.8
    y_at_brake, _ = p.lateral(p.brake_start_s)
    assert y_at_brake == pytest.approx(4.8)
    s_stop, v_stop, _ = p.longitudinal(p.stop_time_s + 1.0)
    assert v_stop == 0.0
    assert s_stop == pytest.approx(32.0 * p.brake_start_s + 32.0**2 / (2 * 7.0))
    _, _, a = p.longitudinal(p.brake_start_s + 0.1)
    assert a == -7.0


def test_time_at_lateral_inverts_lateral():
    p = profile()
    for y in (5.9, 5.0, 3.0, 2.1):
        assert p.lateral(p.time_at_lateral(y))[0] == pytest.approx(y)
    assert p.time_at_lateral(7.0) == math.inf


def test_bad_profile_names_the_field():
    with pytest.raises(ValueError, match="peak_lat_speed_mps"):
        profile(peak_lat_speed_mps=0.0)
