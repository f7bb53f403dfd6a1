"""The compiled sub-step loop against the modular reference implementation."""

import numpy as np
import pytest

from espp_traffic.kernels import compiled_kernels
from espp_traffic.types import Command, Longitudinal
from espp_traffic.vehicle.kernel import _NAMES, kernel_constants
from espp_traffic.vehicle.model import VehicleModel
from espp_traffic.vehicle.params import VEHICLE_CLASSES, vehicle_params

VEHICLES = sorted(VEHICLE_CLASSES)


def _random_command(rng):
    steer = rng.uniform(-0.6, 0.6)
    kind = rng.integers(3)
    if kind == 0:
        return Command(steer, Longitudinal.FULL_BRAKE)
    if kind == 1:
        target = None if rng.random() < 0.5 else rng.uniform(0.0, 45.0)
        return Command(steer, Longitudinal.HOLD_SPEED, target)
    return Command(steer, Longitudinal.ACCEL, None, rng.uniform(-12.0, 8.0))


def test_constant_layout_is_complete():
    k = kernel_constants(
        VehicleModel(vehicle_params("truck"), 0.8)._c,
        VehicleModel(vehicle_params("truck"), 0.8).abs_params,
    )
    assert k.shape == (len(_NAMES),) == (55,)
    assert np.all(np.isfinite(k))


@pytest.mark.parametrize("seed", range(6))
def test_kernel_matches_reference_on_random_programs(seed):
    rng = np.random.default_rng(seed)
    vehicle = VEHICLES[seed % len(VEHICLES)]
    mu = float(rng.uniform(0.1, 1.2))
    speed = float(rng.uniform(0.0, 40.0))
    fast = VehicleModel(vehicle_params(vehicle), mu, speed_mps=speed)
    ref = VehicleModel(vehicle_params(vehicle), mu, speed_mps=speed)
    fast.use_kernel = True
    ref.use_kernel = False
    for _ in range(8):
        cmd = _random_command(rng)
        for _ in range(int(rng.integers(1, 60))):
            fast.advance(cmd, 0.01)
            ref.advance(cmd, 0.01)
            a, b = fast.state_vector(), ref.state_vector()
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
            assert fast.diagnostics.abs_active == ref.diagnostics.abs_active
            fe, re = fast.ego_state(), ref.ego_state()
            assert fe.ax_mps2 == pytest.approx(re.ax_mps2, rel=1e-9, abs=1e-9)
            assert fe.ay_mps2 == pytest.approx(re.ay_mps2, rel=1e-9, abs=1e-9)
            assert fast._last_input == pytest.approx(ref._last_input, rel=1e-9, abs=1e-6)


def test_kernel_is_compiled_unless_switched_off():
    from espp_traffic.vehicle.kernel import advance_substeps

    assert hasattr(advance_substeps, "py_func")
    assert VehicleModel(vehicle_params("sedan"), 1.0).use_kernel == compiled_kernels()


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_saturation_flag_matches_the_diagnostics_on_random_states(vehicle):
    """``VehicleModel.tyre_saturated`` (the compiled flag) is the diagnostics' flag."""
    from espp_traffic.vehicle.kernel import tyre_saturated

    rng = np.random.default_rng(len(vehicle))
    model = VehicleModel(vehicle_params(vehicle), float(rng.uniform(0.2, 1.2)))
    model.use_kernel = True
    rw = model.params.wheel_radius_m
    seen = {True: 0, False: 0}
    for i in range(600):
        vx = float(rng.uniform(-1.0, 45.0))
        mild = i % 2 == 0  # half near straight rolling, half anywhere
        slip = float(rng.normal(0.0, 0.01) if mild else rng.uniform(-1.0, 0.3))
        state = [
            0.0,
            0.0,
            0.0,
            vx,
            float(rng.normal(0.0, 0.05 if mild else 3.0)),
            float(rng.normal(0.0, 0.02 if mild else 0.3)),
            max(0.0, vx * (1.0 + slip) / rw),
            max(0.0, vx * (1.0 + float(rng.normal(0.0, 0.01 if mild else 0.1))) / rw),
            float(rng.uniform(-0.02, 0.02) if mild else rng.uniform(-0.5, 0.5)),
        ]
        model._s = state
        expected = model.diagnostics.tyre_saturated
        assert model.tyre_saturated == expected
        assert tyre_saturated.py_func(np.array(state), model._k, 0.95) == expected
        seen[expected] += 1
    assert seen[True] > 50 and seen[False] > 50  # both sides of the flag were exercised
