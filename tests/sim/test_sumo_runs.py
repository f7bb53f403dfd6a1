"""Whole runs through ``run_one`` in SUMO: error rows, determinism, the verdict."""

import pytest

from espp_traffic.runner import run_one
from espp_traffic.schema import WALL_CLOCK_COLUMNS, RunSpec, ScenarioParams
from espp_traffic.sim.network import NETS_DIR

pytestmark = pytest.mark.sumo


def spec(seed=0, **kw):
    return RunSpec(
        run_id="r", planner="espp_apf", seed=seed, scenario=ScenarioParams(backend="sumo", **kw)
    )


def test_a_sumo_failure_becomes_an_error_row_and_the_next_run_works():
    bad = run_one(spec(), sumo_args=("--no-such-option",))
    assert bad.result.status == "error"
    assert bad.result.end_reason == "error"
    assert "SUMO failed to start" in bad.result.error  # SUMO's own message follows
    # identity and scenario are kept, so a batch loses nothing
    assert bad.result.ego_speed_mps == 30.0 and bad.result.planner == "espp_apf"
    good = run_one(spec())
    assert good.result.status == "ok", good.result.error


def test_a_network_sumo_refuses_gives_sumos_own_message_in_the_row(tmp_path):
    # the shipped network without its start junction: our reader takes it, SUMO does not
    text = (NETS_DIR / "paper.net.xml").read_text()
    broken = "\n".join(ln for ln in text.splitlines() if '<junction id="start"' not in ln)
    net = tmp_path / "broken.net.xml"
    net.write_text(broken)
    bad = run_one(spec(network=str(net)))
    assert bad.result.status == "error"
    assert "SUMO failed to start" in bad.result.error
    assert "Unknown from-node 'start' for edge 'road'" in bad.result.error
    assert run_one(spec()).result.status == "ok"


def test_same_seed_same_row_different_seed_different_traffic():
    def row(seed):
        r = run_one(spec(seed, traffic_vph=1500.0)).result.model_dump()
        return {k: v for k, v in r.items() if k not in WALL_CLOCK_COLUMNS}

    a, b = row(3), row(3)
    assert a == b
    c = row(4)
    assert c["seed"] == 4
    assert {k: v for k, v in c.items() if k != "seed"} != {
        k: v for k, v in a.items() if k != "seed"
    }


def test_paper_scene_in_sumo_espp_stops_in_the_shoulder_and_sumo_agrees_on_contact():
    espp = run_one(spec()).result
    assert espp.safe_stop and not espp.collision and espp.sumo_collision is False
    cpf = run_one(spec().model_copy(update={"planner": "cpf_cs"})).result
    assert cpf.collision and cpf.collision_with == "cutter"
    assert cpf.sumo_collision is True  # SUMO's own check sees the same contact
