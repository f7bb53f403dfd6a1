"""Parameter sets and the planner configuration's overrides."""

from __future__ import annotations

import pytest

from espp_traffic.control.mpc import CONTROL_PERIOD_S, MPCParams
from espp_traffic.planning.params import APFParams, EsppParams, PlannerConfig


def test_defaults_are_the_papers_tables() -> None:
    a, e = APFParams(), EsppParams()
    assert (a.a_lane, a.zeta_m, a.eta, a.a_obs, a.target_gain) == (20.0, 1.0, 3.0, 150.0, 0.01)
    assert (e.e_y_m, e.e_psi_rad, e.xi) == (0.7, 0.05, 0.2)
    c = PlannerConfig()
    assert c.mu == 0.75 and c.mpc.n_p == 20 and c.mpc.t_s == 0.01


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (APFParams, "w1", 0.4),
        (APFParams, "zeta_m", 0.0),
        (APFParams, "psi_max_rad", 2.0),
        (EsppParams, "stop_grid_nx", 1),
        (EsppParams, "abs_efficiency", 1.5),
        (EsppParams, "max_ip_fraction", 1.0),
        (PlannerConfig, "mu", 0.0),
        (PlannerConfig, "reaction_time_s", -0.1),
    ],
)
def test_bad_values_name_the_field(cls, field, value) -> None:
    with pytest.raises(ValueError, match=field):
        cls(**{field: value})


def test_overrides_by_qualified_and_bare_name() -> None:
    c = PlannerConfig().with_overrides(
        {"apf.a_obs": 300.0, "xi": 0.5, "mpc.n_c": 4.0, "mu": 0.5, "espp.stop_grid_ny": 5}
    )
    assert c.apf.a_obs == 300.0 and c.espp.xi == 0.5 and c.mu == 0.5
    assert c.mpc.n_c == 4 and isinstance(c.mpc.n_c, int) and c.espp.stop_grid_ny == 5
    assert PlannerConfig().apf.a_obs == 150.0  # frozen: the original is untouched
    c2 = PlannerConfig.from_overrides({"eta": 5.0}, mu=0.4, reaction_time_s=0.5)
    assert (c2.apf.eta, c2.mu, c2.reaction_time_s) == (5.0, 0.4, 0.5)


def test_unknown_or_ambiguous_names_list_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown; allowed: .*apf\.a_obs"):
        PlannerConfig().with_overrides({"a_obstacle": 1.0})
    # psi_max_rad is in both APFParams and MPCParams: only the qualified name works
    with pytest.raises(ValueError, match="psi_max_rad"):
        PlannerConfig().with_overrides({"psi_max_rad": 0.3})
    assert PlannerConfig().with_overrides({"mpc.psi_max_rad": 0.3}).mpc.psi_max_rad == 0.3
    with pytest.raises(ValueError, match="integer"):
        PlannerConfig().with_overrides({"espp.n_b2i": 2.5})
    with pytest.raises(ValueError, match="w1"):
        PlannerConfig().with_overrides({"w1": 0.2})


def test_allowed_names_cover_every_field() -> None:
    names = set(PlannerConfig.allowed_names())
    for group, cls in (("apf", APFParams), ("espp", EsppParams), ("mpc", MPCParams)):
        for f in cls.__dataclass_fields__:
            assert f"{group}.{f}" in names
    assert "psi_max_rad" not in names and "a_obs" in names


@pytest.mark.parametrize("t_s", [0.02, 0.005, 0.0100001])
def test_mpc_sampling_time_must_be_the_control_period(t_s: float) -> None:
    message = r"mpc\.t_s: must equal the control period 0\.01 s"
    with pytest.raises(ValueError, match=message):
        PlannerConfig(mpc=MPCParams(q_psi=0.1, t_s=t_s))
    with pytest.raises(ValueError, match=message):
        PlannerConfig().with_overrides({"mpc.t_s": t_s})
    with pytest.raises(ValueError, match=message):
        PlannerConfig.from_overrides({"t_s": t_s})
    assert PlannerConfig().with_overrides({"mpc.t_s": 0.01}).mpc.t_s == CONTROL_PERIOD_S == 0.01
