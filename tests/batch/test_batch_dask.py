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


def _window_spec(n):
    return BatchSpec(
        name="dask-window",
        planners=["cpf_cs", "espp_apf"],
        sampling={"method": "sobol", "n": n},
        scenario={"ego_speed_mps": {"dist": "uniform", "low": 20, "high": 35}},
        traces="none",
    )


def test_the_dask_client_holds_a_window_of_runs_not_the_batch(cluster):
    from espp_traffic.batch.executor import _run_dask
    from espp_traffic.batch.sampling import BatchRuns

    spec = _window_spec(40)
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

    # tasks of up to 3 runs (fake runs are fast: every task after the first is full)
    _run_dask(stream(), cluster.scheduler_address, spec, fake_run, on_record, None, max_chunk=3)
    assert sorted(done) == sorted(rs.run_id for _, rs in BatchRuns(spec))
    window = 3 * 2  # tasks in flight: three times the cluster's threads
    # built as submitted: at most the window's tasks of 3 runs (and the one run
    # looked ahead at), never the 80 runs at once
    assert max(held) <= window * 3 + 1


def test_runs_grouped_in_tasks_give_the_rows_of_one_run_at_a_time(tmp_path, cluster):
    """Tasks of many runs (the chunk sizes of a fast run function) leave every row as
    the run computed alone in this process; only the order of the rows may differ."""
    from espp_traffic.batch.executor import execute_run
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.sink import format_row
    from espp_traffic.schema import WALL_CLOCK_COLUMNS

    spec = _window_spec(100)
    sizes = []

    def stream():
        yield from BatchRuns(spec)

    records = []
    real_submit = distributed.Client.submit

    def spy(self, fn, runs, *args, **kwargs):
        sizes.append(len(runs))
        return real_submit(self, fn, runs, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(distributed.Client, "submit", spy)
        from espp_traffic.batch.executor import _run_dask

        _run_dask(
            stream(), cluster.scheduler_address, spec, fake_run, records.append, None, n_todo=200
        )
    skip = set(WALL_CLOCK_COLUMNS)

    def comparable(row):
        return {k: v for k, v in format_row(row).items() if k not in skip}

    got = {r.row["run_id"]: comparable(r.row) for r in records}
    want = {
        rs.run_id: comparable(execute_run(rs, i, "none", fake_run, None).row)
        for i, rs in BatchRuns(spec)
    }
    assert len(records) == 200 and got == want
    assert sum(sizes) == 200 and max(sizes) > 1  # grouped, and every run sent once
    assert sizes[:6] == [1] * 6  # the first window: nothing known of a run's length
    assert sizes[-1] == 1  # the tasks shrink as the batch ends


def test_chunk_sizes_follow_the_run_time_and_shrink_at_the_end():
    from espp_traffic.batch.executor import _ChunkSizer

    sizer = _ChunkSizer(slots=4, left=1000, task_s=0.5, max_chunk=64)
    assert sizer.size() == 1  # no run finished yet
    for _ in range(10):
        sizer.finished({"wall_s": 0.1})
    assert sizer.size() == 5  # 0.5 s / 0.1 s a run
    sizer.finished({"wall_s": None})  # no time: not counted
    assert sizer.size() == 5
    fast = _ChunkSizer(slots=4, left=1000, task_s=0.5, max_chunk=64)
    fast.finished({"wall_s": 0.0})
    assert fast.size() == 64  # capped
    fast.submitted(1000 - 20)
    assert fast.size() == 3  # ceil(20 / (2 * 4)): guided by the runs left
    fast.submitted(20)
    assert fast.size() == 1
    slow = _ChunkSizer(slots=4, left=None, task_s=0.5, max_chunk=64)
    slow.finished({"wall_s": 30.0})
    assert slow.size() == 1  # a run longer than a task: one a task


@pytest.mark.parametrize(
    ("kwargs", "field"), [({"task_s": 0.0}, "task_s"), ({"max_chunk": 0}, "max_chunk")]
)
def test_chunk_sizer_refuses_bad_settings(kwargs, field):
    from espp_traffic.batch.executor import _ChunkSizer

    settings = {"slots": 2, "left": 10, "task_s": 0.5, "max_chunk": 8} | kwargs
    with pytest.raises(ValueError, match=f"^{field}: must be"):
        _ChunkSizer(**settings)


def test_a_task_that_killed_its_worker_is_tried_again_run_by_run(tmp_path, cluster):
    """A worker killed during a task of several runs: its runs are tried again one a
    task, so only the run that kills its worker becomes an error row."""
    import batch_fakes

    from espp_traffic.batch.executor import _run_dask
    from espp_traffic.batch.sampling import BatchRuns

    # scenarios 0 and 1, four planners: s00001-espp_apf (exits its process) is the 8th
    # run, in the first task of several runs (runs 7 and 8: the first window's 6 tasks
    # are single runs)
    spec = BatchSpec(
        name="dask-dying",
        planners=["cpf_cs", "apf_fb", "apf_no_lr", "espp_apf"],
        scenario={"ego_speed_mps": [20, 25]},
        traces="none",
    )
    records = []
    _run_dask(
        iter(BatchRuns(spec)),
        cluster.scheduler_address,
        spec,
        batch_fakes.dying_run,
        records.append,
        None,
        task_s=1e3,
        max_chunk=4,
    )
    rows = {r.row["run_id"]: r.row for r in records}
    assert len(records) == len(rows) == 8
    bad = rows.pop("s00001-espp_apf")
    assert bad["status"] == "error" and "KilledWorker" in bad["error"]
    assert bad["scenario_index"] == 1
    assert {r["status"] for r in rows.values()} == {"ok"}
