"""The same batch on a real local Dask cluster gives the local pool's rows."""

from __future__ import annotations

import distributed
import pytest
from batch_fakes import comparable_rows, fake_run

from espp_traffic.batch.executor import run_batch
from espp_traffic.batch.sink import read_rows
from espp_traffic.batch.spec import BatchSpec

pytestmark = pytest.mark.dask


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        silence_logs=40,
    ) as c:
        yield c


def test_dask_matches_the_local_pool(tmp_path, cluster):
    spec = BatchSpec(
        name="dask",
        planners=["cpf_cs", "apf_fb", "espp_apf"],
        sampling={"method": "lhs", "n": 5},
        scenario={
            "ego_speed_mps": {"dist": "uniform", "low": 20, "high": 35},
            "vehicle": ["sedan", "truck"],
        },
    )
    local = run_batch(spec, tmp_path / "local", workers=2, run_fn=fake_run)
    seen = []
    remote = run_batch(
        spec,
        tmp_path / "dask",
        scheduler=cluster.scheduler_address,
        run_fn=fake_run,
        progress=seen.append,
    )
    assert (remote.done, remote.failed, remote.total) == (local.done, 0, 15)
    assert comparable_rows(tmp_path / "dask") == comparable_rows(tmp_path / "local")
    assert [p.done for p in seen] == list(range(1, 16))
    local_traces = {p.name for p in (tmp_path / "local" / "traces").glob("*.csv")}
    assert {p.name for p in (tmp_path / "dask" / "traces").glob("*.csv")} == local_traces


def test_dask_stop_and_resume(tmp_path, cluster):
    spec = BatchSpec(
        name="dask-resume",
        planners=["cpf_cs", "espp_apf"],
        scenario={"ego_speed_mps": [20, 25, 30, 35, 40]},
    )
    seen = []
    first = run_batch(
        spec,
        tmp_path,
        scheduler=cluster.scheduler_address,
        run_fn=fake_run,
        progress=seen.append,
        should_stop=lambda: len(seen) >= 2,
    )
    assert first.stopped and 2 <= first.done < 10
    assert len(read_rows(tmp_path)) == first.done
    second = run_batch(spec, tmp_path, scheduler=cluster.scheduler_address, run_fn=fake_run)
    assert second.skipped == first.done and second.done == 10 - first.done
    assert len(comparable_rows(tmp_path)) == 10


def test_dask_task_errors_are_rows(tmp_path, cluster):
    import batch_fakes

    spec = BatchSpec(
        name="dask-err", planners=["cpf_cs", "espp_apf"], scenario={"ego_speed_mps": [20, 25]}
    )
    out = run_batch(
        spec, tmp_path, scheduler=cluster.scheduler_address, run_fn=batch_fakes.raising_run
    )
    rows = {r["run_id"]: r for r in read_rows(tmp_path)}
    assert out.failed == 1 and rows["s00000-cpf_cs"]["error"] == "RuntimeError: solver exploded"


def test_the_dask_client_holds_a_window_of_runs_not_the_batch(cluster):
    from espp_traffic.batch.executor import _run_dask
    from espp_traffic.batch.sampling import BatchRuns

    spec = BatchSpec(
        name="dask-window",
        planners=["cpf_cs", "espp_apf"],
        sampling={"method": "sobol", "n": 20},
        scenario={"ego_speed_mps": {"dist": "uniform", "low": 20, "high": 35}},
        traces="none",
    )
    pulled = 0

    def stream():
        nonlocal pulled
        for run in BatchRuns(spec):
            pulled += 1
            yield run

    held = []
    done = []

    def on_record(record):
        done.append(record.row["run_id"])
        held.append(pulled - len(done))

    _run_dask(stream(), cluster.scheduler_address, spec, fake_run, on_record, None)
    assert sorted(done) == sorted(rs.run_id for _, rs in BatchRuns(spec))
    window = 2 * 2  # twice the cluster's threads
    assert max(held) <= window  # built as submitted, never the 40 runs at once
