"""docs/architecture.md, "Adding a cut-in generator", exercised end to end.

A generator defined here, registered by name, chosen by a RunSpec and run in a
real SUMO (libsumo) closed loop: the cutter steps sideways at a constant
lateral speed from a fixed time, and the shared severity monitor records its
crossing at the hand-computed time.
"""

from __future__ import annotations

import math

import pytest

from espp_traffic.cutin_severity import bumper_gap_m
from espp_traffic.runner import run_one
from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.sim.cutins import CutinContext, TriggeredCutin, cutin_names, register_cutin
from espp_traffic.sim.cutins import registry as cutin_registry
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.world import CUTTER_ID

pytestmark = pytest.mark.sumo

START_S = 0.5  # the side step starts half a second after the takeover
LAT_MPS = 1.0  # constant lateral speed, to the right


class SideStep(TriggeredCutin):
    """From ``START_S`` the cutter moves right at ``LAT_MPS`` into the ego lane's centre."""

    def __init__(self, ctx: CutinContext) -> None:
        super().__init__(ctx)
        self.origin: tuple[float, float, float, float] | None = None  # t0, x0, y0, v

    def at_control_step(self, t_s: float, ego: EgoState, *, first: bool) -> None:
        if not self.started and t_s >= START_S - 1e-9:
            o = self.cutter(t_s)  # as perceived (SUMO's last report, extrapolated)
            self.origin = (t_s, o.x_m, o.y_m, o.vx_mps)
            self.begin(t_s, bumper_gap_m(self.ctx.ego_front_x_m(ego), o))
        self.record(t_s, ego)  # the shared severity monitor

    def exact_state(self, t_s: float) -> ObstacleState | None:
        if self.origin is None or t_s < self.origin[0]:
            return None
        t0, x0, y0, v = self.origin
        y_target = self.config.ego_lane_y_m
        y = max(y_target, y0 - LAT_MPS * (t_s - t0))
        lat = -LAT_MPS if y > y_target else 0.0
        p = self.config.cutter_params
        return ObstacleState(
            CUTTER_ID,
            x0 + v * (t_s - t0),
            y,
            math.atan2(lat, v),
            math.hypot(v, lat),
            0.0,
            p.length_m,
            p.width_m,
            lat_speed_mps=lat,
        )

    def before_sumo_step(self, t_next_s: float) -> None:
        state = self.exact_state(t_next_s)
        if state is not None:
            self.ctx.push_cutter_pose(state)  # SUMO's cutter follows, so traffic sees it


@pytest.fixture
def side_step(monkeypatch: pytest.MonkeyPatch) -> list[SideStep]:
    """Registers ``side_step`` for one test; collects the generators it makes."""
    monkeypatch.setattr(cutin_registry, "CUTINS", cutin_registry.CUTINS.copy())
    made: list[SideStep] = []

    def factory(ctx: CutinContext) -> SideStep:
        made.append(SideStep(ctx))
        return made[-1]

    register_cutin("side_step", factory)
    return made


def test_a_generator_defined_here_runs_in_sumo_through_a_run_spec(side_step) -> None:
    assert "side_step" in cutin_names()
    spec = RunSpec(
        run_id="walkthrough",
        planner="espp_apf",
        scenario=ScenarioParams(backend="sumo", cutin="side_step", time_limit_s=3.0),
    )
    out = run_one(spec, trace=True)
    r = out.result
    assert r.status == "ok", r.error
    assert r.cutin == "side_step"
    (gen,) = side_step
    info = gen.info
    # hand-computed: the near side (y - 0.8) leaves the lane centre y = 6 and reaches
    # the lane edge y = 4 after (6 - 0.8 - 4) / 1 m/s = 1.2 s
    assert info.start_time_s == pytest.approx(START_S, abs=1e-9)
    assert info.cross_time_s == pytest.approx(START_S + 1.2, abs=1e-6)
    assert r.cutin_peak_lat_speed_mps == pytest.approx(LAT_MPS, abs=1e-12)
    assert r.cutin_gap_m == info.gap_at_cross_m
    # the trace (times from the cut-in start) shows the cutter on the straight line
    assert out.trace is not None
    cut = out.trace[out.trace["role"] == "cutter"]
    row = cut.iloc[(cut["t_s"] - 0.6).abs().argmin()]
    assert row["t_s"] == pytest.approx(0.6, abs=1e-9)
    assert row["y_m"] == pytest.approx(6.0 - LAT_MPS * 0.6, abs=1e-6)
