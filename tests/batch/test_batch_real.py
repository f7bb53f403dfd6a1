"""A few real harness runs: worker count, replay, and the Dask cluster change no row."""

from __future__ import annotations

import distributed
import pytest
from batch_fakes import comparable_rows

from espp_traffic.batch.executor import run_batch
from espp_traffic.batch.replay import replay_run
from espp_traffic.batch.sink import read_rows
from espp_traffic.batch.spec import BatchSpec

SPEC = BatchSpec(
    name="real",
    planners=["cpf_cs", "espp_apf"],
    scenario={"backend": "harness", "ego_speed_mps": [25.0, 30.0]},
    traces="all",
)


@pytest.fixture(scope="module")
def local_two(tmp_path_factory):
    out = tmp_path_factory.mktemp("real2")
    outcome = run_batch(SPEC, out, workers=2)
    assert outcome.done == 4
    return out


def test_real_runs_do_not_depend_on_the_worker_count(local_two, tmp_path):
    run_batch(SPEC, tmp_path, workers=1)
    rows = comparable_rows(tmp_path)
    assert rows == comparable_rows(local_two)
    assert all(r["status"] == "ok" for r in rows.values()), rows
    # the same scenario and seed for both planners of a scenario (common random numbers)
    assert rows["s00001-cpf_cs"]["seed"] == rows["s00001-espp_apf"]["seed"]
    assert rows["s00001-cpf_cs"]["ego_speed_mps"] == "30.0"


def test_real_replay_reproduces_the_row(local_two, tmp_path):
    stored = {r["run_id"]: r for r in read_rows(local_two)}
    result = replay_run(local_two, "s00000-espp_apf", tmp_path / "t.csv")
    assert result.matches, result.differences
    assert result.new["collision"] == stored["s00000-espp_apf"]["collision"]
    kept = (local_two / "traces" / "s00000-espp_apf.csv").read_text().splitlines()
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == kept[0]
    assert len((tmp_path / "t.csv").read_text().splitlines()) == len(kept)


@pytest.mark.dask
def test_real_runs_on_dask_match_the_local_pool(local_two, tmp_path):
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as cluster:
        run_batch(SPEC, tmp_path, scheduler=cluster.scheduler_address)
    assert comparable_rows(tmp_path) == comparable_rows(local_two)
