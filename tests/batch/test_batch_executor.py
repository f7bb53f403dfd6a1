"""run_batch on the local pool: determinism, resume, dead workers, time limits, traces."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import batch_fakes
import pandas as pd
import pytest
from batch_fakes import comparable_rows, fake_run

from espp_traffic.batch import executor
from espp_traffic.batch.executor import execute_run, is_failure, run_batch
from espp_traffic.batch.sampling import expand
from espp_traffic.batch.sink import file_columns, format_row, read_rows
from espp_traffic.batch.spec import BatchSpec, spec_hash
from espp_traffic.schema import WALL_CLOCK_COLUMNS

HERE = Path(__file__).parent
PLANNERS = ["cpf_cs", "apf_fb", "espp_apf"]


def grid_spec(n_speeds=4, **kw):
    speeds = [20.0 + 5.0 * i for i in range(n_speeds)]
    return BatchSpec.model_validate(
        {"name": "grid", "planners": PLANNERS, "scenario": {"ego_speed_mps": speeds}} | kw
    )


def expected_rows(spec):
    """The rows computed in this process, one run at a time (the independent answer)."""
    skip = set(WALL_CLOCK_COLUMNS)
    out = {}
    for i, rs in expand(spec):
        row = format_row(fake_run(rs).result.model_dump() | {"scenario_index": i})
        out[rs.run_id] = {k: v for k, v in row.items() if k not in skip}
    return out


def test_one_and_two_workers_give_the_same_rows(tmp_path):
    spec = grid_spec()
    a = run_batch(spec, tmp_path / "w1", workers=1, run_fn=fake_run)
    b = run_batch(spec, tmp_path / "w2", workers=2, run_fn=fake_run)
    assert (a.done, a.failed, a.skipped, a.total) == (12, 0, 0, 12)
    assert (b.done, b.total) == (12, 12)
    rows1, rows2 = comparable_rows(tmp_path / "w1"), comparable_rows(tmp_path / "w2")
    assert rows1 == rows2 == expected_rows(spec)
    traces1 = sorted(p.name for p in (tmp_path / "w1" / "traces").glob("*.csv"))
    traces2 = sorted(p.name for p in (tmp_path / "w2" / "traces").glob("*.csv"))
    assert traces1 == traces2
    header = (tmp_path / "w1" / "runs.csv").read_text().splitlines()[0]
    assert header.split(",") == file_columns()


def test_trace_policies(tmp_path):
    spec = grid_spec(n_speeds=3)
    runs = expand(spec)
    failures = {rs.run_id for _, rs in runs if is_failure(fake_run(rs).result.model_dump())}
    assert 0 < len(failures) < 9  # the fake mixes outcomes
    for policy, expected in (("all", {rs.run_id for _, rs in runs}), ("none", set())):
        records = [execute_run(rs, i, policy, fake_run, None) for i, rs in runs]
        assert {r.row["run_id"] for r in records if r.trace is not None} == expected
    # the default policy, through the pool: exactly the failures' traces are files
    assert spec.traces == "failures"
    run_batch(spec, tmp_path, workers=2, run_fn=fake_run)
    assert {p.stem for p in (tmp_path / "traces").glob("*.csv")} == failures
    name = sorted(failures)[0]
    trace = pd.read_csv(tmp_path / "traces" / f"{name}.csv")
    run = next(rs for _, rs in runs if rs.run_id == name)
    assert list(trace.columns) == list(fake_run(run, trace=True).trace.columns)
    assert trace["x_m"].iloc[1] == pytest.approx(run.scenario.ego_speed_mps * 0.01)


def test_dead_workers_are_error_rows_and_the_batch_goes_on(tmp_path):
    spec = grid_spec()
    outcome = run_batch(spec, tmp_path, workers=2, run_fn=batch_fakes.dying_run)
    assert (outcome.done, outcome.failed, outcome.total) == (12, 2, 12)
    rows = {r["run_id"]: r for r in read_rows(tmp_path)}
    assert len(rows) == 12
    assert rows["s00001-espp_apf"]["status"] == "error"
    assert "exited with code 7" in rows["s00001-espp_apf"]["error"]
    assert rows["s00002-cpf_cs"]["status"] == "error"
    assert "killed by SIGKILL" in rows["s00002-cpf_cs"]["error"]
    # the scenario columns stay filled on an error row, so it still pairs and bins
    assert rows["s00002-cpf_cs"]["ego_speed_mps"] == "30.0"
    assert rows["s00002-cpf_cs"]["scenario_index"] == "2"
    good = {k: v for k, v in comparable_rows(tmp_path).items() if rows[k]["status"] == "ok"}
    expected = expected_rows(spec)
    assert good == {k: expected[k] for k in good}
    assert len(good) == 10


def test_a_run_over_the_time_limit_is_stopped(tmp_path, monkeypatch):
    monkeypatch.setattr(executor, "_KILL_GRACE_S", 0.2)
    spec = grid_spec(n_speeds=2, time_limit_s=1.0)
    t0 = time.monotonic()
    outcome = run_batch(spec, tmp_path, workers=2, run_fn=batch_fakes.hanging_run)
    assert time.monotonic() - t0 < 30.0  # not the hanging run's 60 s
    assert (outcome.done, outcome.failed) == (6, 1)
    row = next(r for r in read_rows(tmp_path) if r["run_id"] == "s00000-espp_apf")
    assert row["status"] == "error" and "time limit of 1 s" in row["error"]


def test_execute_run_in_process():
    spec = grid_spec(n_speeds=1)
    rs = expand(spec)[0][1]
    slow = execute_run(rs, 0, "all", batch_fakes.slow_run, 0.05)
    assert slow.row["status"] == "error" and "time limit of 0.05 s" in slow.row["error"]
    assert slow.trace is None
    raised = execute_run(rs, 0, "none", batch_fakes.raising_run, None)
    assert raised.row["error"] == "RuntimeError: solver exploded"
    assert raised.row["end_reason"] == "error" and raised.row["scenario_index"] == 0
    ok = execute_run(rs, 3, "failures", "batch_fakes:fake_run", None)
    assert ok.row["scenario_index"] == 3
    assert (ok.trace is not None) == is_failure(ok.row)
    bad_ref = execute_run(rs, 0, "none", "no_such_module:run", None)
    assert bad_ref.row["status"] == "error" and "ModuleNotFoundError" in bad_ref.row["error"]


def test_stop_then_resume(tmp_path):
    spec = grid_spec()
    calls = []

    def progress(p):
        calls.append(p)

    first = run_batch(
        spec,
        tmp_path,
        workers=1,
        run_fn=fake_run,
        progress=progress,
        should_stop=lambda: len(calls) >= 3,
    )
    assert first.stopped and first.done == 3 and len(read_rows(tmp_path)) == 3
    assert [p.done for p in calls] == [1, 2, 3] and all(p.total == 12 for p in calls)
    calls.clear()
    second = run_batch(spec, tmp_path, workers=2, run_fn=fake_run, progress=progress)
    assert (second.done, second.skipped, second.stopped) == (9, 3, False)
    assert calls[0].done == 4 and calls[-1].done == 12 and calls[-1].eta_s == 0.0
    assert calls[-1].rate_per_min > 0
    assert comparable_rows(tmp_path) == expected_rows(spec)
    third = run_batch(spec, tmp_path, workers=2, run_fn=fake_run)
    assert (third.done, third.skipped) == (0, 12)


def test_kill_the_batch_then_resume(tmp_path):
    spec = grid_spec(n_speeds=6)
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(spec.model_dump_json())
    out = tmp_path / "out"
    script = textwrap.dedent(
        f"""
        import batch_fakes
        from espp_traffic.batch import load_spec, run_batch
        run_batch(load_spec({str(spec_file)!r}), {str(out)!r}, workers=2,
                  run_fn=batch_fakes.slow_run)
        """
    )
    env = os.environ | {"PYTHONPATH": str(HERE)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if (out / "runs.csv").exists() and len(read_rows(out)) >= 4:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the batch and its workers, mid-run
    finally:
        proc.wait(timeout=10)
    n_before = len(read_rows(out))
    assert 4 <= n_before < 18
    with (out / "runs.csv").open("a") as fh:  # as if killed in the middle of a write
        fh.write("s00017-espp_apf,espp_apf,12")
    outcome = run_batch(spec, out, workers=2, run_fn=fake_run)
    assert outcome.skipped == n_before and outcome.done == 18 - n_before
    assert comparable_rows(out) == expected_rows(spec)
    assert len(read_rows(out)) == 18


def test_another_spec_is_refused(tmp_path):
    a, b = grid_spec(n_speeds=1), grid_spec(n_speeds=2)
    run_batch(a, tmp_path, workers=1, run_fn=fake_run)
    with pytest.raises(ValueError, match=rf"{tmp_path}.*{spec_hash(a)}.*{spec_hash(b)}"):
        run_batch(b, tmp_path, workers=1, run_fn=fake_run)
    with pytest.raises(ValueError, match="workers: must be at least 1"):
        run_batch(a, tmp_path / "x", workers=0, run_fn=fake_run)


def test_workers_that_cannot_start_stop_the_batch_without_rows(tmp_path):
    spec = grid_spec(n_speeds=2)
    with pytest.raises(RuntimeError, match=r"3 worker processes in a row died before starting"):
        run_batch(spec, tmp_path, workers=2, run_fn=batch_fakes.DiesOnArrival())
    assert read_rows(tmp_path) == []  # nothing recorded as done: a rerun runs everything
    outcome = run_batch(spec, tmp_path, workers=1, run_fn=fake_run)
    assert (outcome.done, outcome.skipped) == (6, 0)
