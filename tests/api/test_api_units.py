"""The service's parts in-process: run counting, the job store, settings, the job runner."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from api_fakes import quick_run
from pydantic import ValidationError

from api.core.config import Settings
from api.jobs import JobRunner, count_runs, job_dir
from api.results import runs_records
from api.store import IdempotencyConflict, JobStore, QueueFull
from espp_traffic.batch import expand, load_spec, parse_spec, spec_hash
from espp_traffic.batch.executor import Progress, execute_run
from espp_traffic.batch.sink import RunsWriter, open_results_dir, status_counts


def _spec(**extra: Any) -> dict:
    return {"name": "u", "planners": ["cpf_cs", "espp_apf"], **extra}


@pytest.mark.parametrize(
    "raw",
    [
        _spec(),
        _spec(scenario={"ego_speed_mps": [20.0, 25.0, 30.0], "mu": [0.5, 0.75]}),
        _spec(scenario={"mu": 0.6}, planner_params={"apf.a_obs": [1.0, 2.0]}),
        _spec(sampling={"method": "random", "n": 7}, scenario={"mu": [0.5, 0.9]}),
        _spec(
            sampling={"method": "lhs", "n": 5},
            scenario={"mu": {"dist": "uniform", "low": 0.4, "high": 0.9}},
        ),
    ],
)  # fmt: skip
def test_count_runs_matches_expand(raw: dict) -> None:
    spec = parse_spec(raw)
    assert count_runs(spec) == len(expand(spec))


def test_count_runs_paper_preset() -> None:
    assert count_runs(load_spec("paper")) == len(expand(load_spec("paper"))) == 16


# ----------------------------------------------------------------------------- store


def _create(store: JobStore, spec: dict | None = None, **kw: Any) -> Any:
    s = parse_spec(spec or _spec())
    return store.create(
        name=s.name, spec=s.model_dump(mode="json"), spec_hash=spec_hash(s), runs_total=2, **kw
    )


def test_store_is_wal_and_survives_reopening(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    assert store.journal_mode() == "wal"
    job, new = _create(store)
    assert new and job.status == "queued" and len(job.id) == 32
    store.close()
    again = JobStore(tmp_path / "jobs.sqlite")
    assert again.get(job.id) == job
    again.close()
    again.close()  # safe twice
    with pytest.raises(ValueError, match="needs a file"):
        JobStore(Path(":memory:"))


def test_store_idempotency_and_queue_limit(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    a, new_a = _create(store, idempotency_key="k")
    b, new_b = _create(store, idempotency_key="k")
    assert (new_a, new_b) == (True, False) and a.id == b.id
    with pytest.raises(IdempotencyConflict) as err:
        _create(store, _spec(seed=9), idempotency_key="k")
    assert err.value.job.id == a.id
    with pytest.raises(QueueFull):
        _create(store, max_queued=1)
    # a retried key is answered even with a full queue: it creates nothing
    assert _create(store, idempotency_key="k", max_queued=1)[0].id == a.id
    assert store.count("queued") == 1


def test_store_idempotency_under_concurrent_retries(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    ids: list[str] = []
    lock = threading.Lock()

    def submit() -> None:
        job, _ = _create(store, idempotency_key="same")
        with lock:
            ids.append(job.id)

    threads = [threading.Thread(target=submit) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(ids) == 8 and len(set(ids)) == 1
    assert store.list_jobs()[1] == 1


def test_store_claim_requeue_cancel(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    first, _ = _create(store)
    second, _ = _create(store)
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == first.id and claimed.status == "running"
    assert claimed.attempts == 1 and claimed.started_at is not None
    assert store.requeue_running() == [first.id]  # a restart after a crash
    # a job that ran before goes first
    assert store.claim_next().id == first.id  # type: ignore[union-attr]
    # cancelling: queued -> cancelled at once; running -> flagged only
    after = store.request_cancel(second.id)
    assert after is not None and after.status == "cancelled" and after.finished_at
    running = store.request_cancel(first.id)
    assert running is not None and running.status == "running" and running.cancel_requested
    assert store.claim_next() is None
    with pytest.raises(ValueError, match="status: 'running'"):
        store.finish(first.id, "running")
    jobs, total = store.list_jobs(status="cancelled")
    assert total == 1 and [j.id for j in jobs] == [second.id]


# ----------------------------------------------------------------------------- settings


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("ESPP_MAX_QUEUED_JOBS", "3")
    monkeypatch.setenv("ESPP_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("ESPP_API_TOKEN", "")
    s = Settings()
    assert s.max_queued_jobs == 3 and s.data_dir == tmp_path and s.api_token is None
    assert s.jobs_dir == tmp_path / "jobs" and s.db_path == tmp_path / "jobs.sqlite"
    assert Settings(max_queued_jobs=5).max_queued_jobs == 5  # flags override the environment


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("port", 70000, "less than or equal to 65535"),
        ("max_runs_per_job", 0, "greater than or equal to 1"),
        ("job_time_limit_s", 0.0, "greater than 0"),
        ("run_fn", "os.system", "String should match pattern"),
    ],
)
def test_settings_reject_bad_values(field: str, value: Any, needle: str) -> None:
    with pytest.raises(ValidationError, match=needle) as err:
        Settings(**{field: value})
    assert err.value.errors()[0]["loc"] == (field,)


# ----------------------------------------------------------------------------- job runner


class FakeBatch:
    """``run_batch`` in-process: the real sink and row builder, runs one by one."""

    def __init__(
        self, *, stop_after: int | None = None, fail: bool = False, run: Any = quick_run
    ) -> None:
        self.stop_after = stop_after
        self.fail = fail
        self.run = run
        self.calls = 0

    def __call__(self, spec: Any, out: Path, *, progress: Any, should_stop: Any, **_: Any) -> None:
        self.calls += 1
        if self.fail:
            raise ValueError("out: the folder holds another spec")
        runs = expand(spec)
        existing = open_results_dir(out, spec, len(runs))
        todo = [(i, rs) for i, rs in runs if rs.run_id not in existing]
        with RunsWriter(out) as writer:
            for n, (i, rs) in enumerate(todo):
                if should_stop() or (self.stop_after is not None and n >= self.stop_after):
                    return
                writer.append(execute_run(rs, i, "none", self.run, None).row)
                progress(Progress(len(existing) + n + 1, 0, len(runs), len(existing), 60.0, 1.0))


def _runner(tmp_path: Path, batch: Any, **settings: Any) -> tuple[JobRunner, JobStore, Settings]:
    s = Settings(data_dir=tmp_path, **settings)
    store = JobStore(s.db_path)
    return JobRunner(s, store, batch), store, s


def _submit(store: JobStore, raw: dict) -> Any:
    spec = parse_spec(raw)
    store.create(
        name=spec.name,
        spec=json.loads(json.dumps(spec.model_dump(mode="json"))),
        spec_hash=spec_hash(spec),
        runs_total=count_runs(spec),
    )
    return store.claim_next()


def test_runner_success_writes_statistics(tmp_path: Path) -> None:
    runner, store, s = _runner(tmp_path, FakeBatch())
    job = _submit(store, _spec(scenario={"ego_speed_mps": [20.0, 30.0]}))
    assert runner.run_job(job) == "succeeded"
    after = store.get(job.id)
    assert after is not None and (after.runs_done, after.runs_failed, after.error) == (4, 0, None)
    assert (job_dir(s, job.id) / "summary.csv").is_file()
    assert status_counts(job_dir(s, job.id)) == (4, 0)
    assert {r["run_id"] for r in runs_records(s, after)} == {
        rs.run_id for _, rs in expand(parse_spec(job.spec))
    }


def test_runner_failure_and_time_limit(tmp_path: Path) -> None:
    runner, store, _ = _runner(tmp_path, FakeBatch(fail=True))
    job = _submit(store, _spec())
    assert runner.run_job(job) == "failed"
    assert store.get(job.id).error == "ValueError: out: the folder holds another spec"  # type: ignore[union-attr]

    runner, store, _ = _runner(tmp_path / "t", FakeBatch(), job_time_limit_s=1e-9)
    job = _submit(store, _spec())
    assert runner.run_job(job) == "failed"
    after = store.get(job.id)
    assert after is not None and after.runs_done == 0
    assert "time limit of 1e-09 s (job_time_limit_s)" in (after.error or "")


def _failing_run(spec: Any, *, trace: bool = False) -> Any:
    raise RuntimeError("solver exploded")


def _failing_at_20(spec: Any, *, trace: bool = False) -> Any:
    if spec.scenario.ego_speed_mps == 20.0:
        raise RuntimeError("solver exploded")
    return quick_run(spec, trace=trace)


def test_runner_records_failed_runs(tmp_path: Path) -> None:
    """All runs failed: the job failed, saying so; some failed: succeeded with the count."""
    from api.models import JobPublic

    runner, store, _ = _runner(tmp_path / "all", FakeBatch(run=_failing_run))
    job = _submit(store, _spec(scenario={"ego_speed_mps": [20.0, 30.0]}))
    assert runner.run_job(job) == "failed"
    after = store.get(job.id)
    assert after is not None and (after.runs_done, after.runs_failed) == (4, 4)
    assert after.error == "every run ended in an error (4 rows with status = error)"

    runner, store, _ = _runner(tmp_path / "some", FakeBatch(run=_failing_at_20))
    job = _submit(store, _spec(scenario={"ego_speed_mps": [20.0, 30.0]}))
    assert runner.run_job(job) == "succeeded"
    after = store.get(job.id)
    assert after is not None and after.error is None
    public = json.loads(JobPublic.from_record(after, detail=True).model_dump_json())
    assert public["progress"]["failed"] == 2 and public["progress"]["done"] == 4


def test_runner_cancel_and_drain_then_resume(tmp_path: Path) -> None:
    batch = FakeBatch(stop_after=1)
    runner, store, s = _runner(tmp_path, batch)
    job = _submit(store, _spec(scenario={"ego_speed_mps": [20.0, 30.0]}))
    runner.begin_drain()
    assert runner.run_job(job) == "queued"  # drained: nothing ran, resumable
    batch.stop_after = 1
    runner, store, s = _runner(tmp_path, batch)
    job = store.claim_next()
    assert job is not None and job.attempts == 2
    assert runner.run_job(job) == "failed"  # the batch ended early by itself
    assert "ended with 1 of 4 runs" in (store.get(job.id).error or "")  # type: ignore[union-attr]

    job = _submit(store, _spec(name="c", scenario={"ego_speed_mps": [20.0, 30.0]}))
    store.request_cancel(job.id)
    assert runner.run_job(job) == "cancelled"
    batch.stop_after = None
    other = _submit(store, _spec(name="d", scenario={"ego_speed_mps": [20.0, 30.0]}))
    assert runner.run_job(other) == "succeeded"
    assert status_counts(job_dir(s, other.id)) == (4, 0)


def test_a_resumed_job_with_a_row_torn_in_the_middle_reruns_it(tmp_path: Path) -> None:
    from espp_traffic.batch import run_batch

    runner, store, s = _runner(tmp_path, run_batch, workers=1, run_fn="api_fakes:quick_run")
    job = _submit(store, _spec(scenario={"ego_speed_mps": [20.0, 25.0, 30.0]}))
    assert runner.run_job(job) == "succeeded"
    runs = s.jobs_dir / job.id / "runs.csv"
    lines = runs.read_text().splitlines(keepends=True)
    victim = lines[2].split(",")[0]
    lines[2] = lines[2][:40] + "\n"  # torn in the middle of the file
    runs.write_text("".join(lines))
    store.finish(job.id, "failed", error="torn by hand")
    after, requeued = store.resume(job.id)
    assert requeued and after is not None and after.status == "queued"
    job = store.claim_next()
    assert job is not None
    assert runner.run_job(job) == "succeeded"
    ids = [r.split(",")[0] for r in runs.read_text().splitlines()[1:]]
    assert sorted(ids) == sorted({*ids}) and len(ids) == 6 and ids[-1] == victim
    assert store.get(job.id).runs_done == 6  # type: ignore[union-attr]


def test_resume_takes_a_failed_or_cancelled_job_and_nothing_else(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    ids = {}
    for name in ("queued", "running", "succeeded", "failed", "cancelled"):
        job, _ = store.create(name=name, spec={}, spec_hash=name, runs_total=1)
        ids[name] = job.id
    # four claims take the four oldest jobs (queued ... failed) in order; then each
    # one is given its state ("cancelled" is still queued: its cancel ends it at once)
    claimed = [store.claim_next("r") for _ in range(4)]
    assert [j.id for j in claimed if j is not None] == list(ids.values())[:4]
    store.finish(ids["succeeded"], "succeeded", runner="r")
    store.finish(ids["failed"], "failed", error="disk full: x", runner="r")
    store.request_cancel(ids["cancelled"])
    store.finish(ids["cancelled"], "cancelled", runner="r")
    store.finish(ids["queued"], "queued", runner="r")
    for name in ("queued", "running", "succeeded"):
        after, requeued = store.resume(ids[name])
        assert not requeued and after is not None and after.status == name
    for name in ("failed", "cancelled"):
        after, requeued = store.resume(ids[name])
        assert requeued and after is not None and after.status == "queued"
        assert after.error is None and not after.cancel_requested and after.finished_at is None
    assert store.resume("0" * 32) == (None, False)


def test_a_runner_thread_outlives_any_exception_and_fails_the_job_with_it(
    tmp_path: Path,
) -> None:
    runner, store, _ = _runner(tmp_path, FakeBatch(), poll_interval_s=0.05)
    job, _ = store.create(name="x", spec={}, spec_hash="x", runs_total=1)

    def broken(claimed: Any) -> str:
        raise RuntimeError("the store answered nonsense")

    runner.run_job = broken  # type: ignore[method-assign]
    runner.start()
    try:
        wait = time.monotonic() + 30
        while (store.get(job.id).status != "failed") and time.monotonic() < wait:  # type: ignore[union-attr]
            time.sleep(0.05)
        after = store.get(job.id)
        assert after is not None and after.status == "failed"
        assert after.error == "the job runner failed: RuntimeError: the store answered nonsense"
        assert runner.alive()
    finally:
        runner.stop(5)
