"""The manoeuvre report and its command line."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from espp_traffic.cli import main as cli
from espp_traffic.cli.vehicle_report import main as cli_main
from espp_traffic.vehicle.params import G_MPS2, vehicle_params
from espp_traffic.vehicle.report import (
    linear_bicycle,
    linear_ramp_step_yaw_rate,
    vehicle_report,
)

KEYS = {"test", "quantity", "unit", "measured", "reference", "ratio", "note"}


@pytest.mark.parametrize(("vehicle", "mu"), [("sedan", 1.0), ("van", 0.5)])
def test_report_rows_agree_with_closed_forms(vehicle, mu):
    rows = vehicle_report(vehicle_params(vehicle), mu)
    assert len(rows) == 7
    for row in rows:
        assert set(row) == KEYS
        assert row["ratio"] == pytest.approx(row["measured"] / row["reference"])
    by = {(r["test"], r["reference"]): r for r in rows}
    friction = by[("abs_stop_30mps", 30.0**2 / (2 * mu * G_MPS2))]
    assert 1.0 < friction["ratio"] < 1.1  # build-up adds distance, never removes it
    decel = by[("abs_stop_30mps", mu * G_MPS2)]
    assert 0.9 < decel["ratio"] <= 1.0 + 1e-3  # ABS efficiency a / (mu g)
    for row in rows:
        if "expected within 5 %" in row["note"]:
            assert row["ratio"] == pytest.approx(1.0, abs=0.05), row
    for row in rows:  # the step-steer rows: gain and response time
        if row["test"].startswith("step_steer"):
            assert row["ratio"] == pytest.approx(1.0, abs=0.05), row


def test_linear_closed_form_matches_numerical_integration():
    a, b = linear_bicycle(vehicle_params("suv"), 0.8, 25.0)
    ramp, steer = 0.01, 0.02
    t = np.linspace(0.0, 2.0, 201)

    def rhs(tt, x):
        return a @ x + b * steer * min(tt / ramp, 1.0)

    sol = solve_ivp(rhs, (0.0, 2.0), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-13, max_step=1e-3)
    np.testing.assert_allclose(linear_ramp_step_yaw_rate(a, b, steer, ramp, t), sol.y[1], atol=1e-8)
    np.testing.assert_allclose(
        linear_ramp_step_yaw_rate(a, b, steer, 0.0, t[1:])[-1],
        -steer * np.linalg.solve(a, b)[1],
        rtol=1e-6,
    )


def test_linear_steady_gain_is_the_understeer_formula():
    p = vehicle_params("pickup")
    a, b = linear_bicycle(p, 1.0, 30.0)
    k = p.understeer_gradient_rad_per_mps2(1.0)
    assert -np.linalg.solve(a, b)[1] == pytest.approx(30.0 / (p.wheelbase_m + k * 900.0))


def test_cli_json_and_table(capsys):
    assert cli_main(SimpleNamespace(vehicle="truck", mu=0.8, json=True)) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [set(r) for r in rows] == [KEYS] * 7
    assert all(math.isfinite(r["measured"]) for r in rows)
    assert cli(["vehicle-report", "--vehicle", "suv"]) == 0
    out = capsys.readouterr().out
    assert "steady_cornering_20mps" in out and "yaw_rate_t90_s" in out


@pytest.mark.parametrize("mu", [0.05, 1.3, math.nan])
def test_bad_mu_is_a_value_error_naming_mu(mu, capsys):
    with pytest.raises(ValueError, match="mu"):
        vehicle_report(vehicle_params("sedan"), mu)
    with pytest.raises(ValueError, match="mu"):
        cli_main(SimpleNamespace(vehicle="sedan", mu=mu, json=False))
    assert cli(["vehicle-report", "--mu", str(mu)]) == 2
    assert "mu" in capsys.readouterr().err
