"""The running reader of ``runs.csv`` (``api.live``), in-process: counts, pages, cursors
and running statistics against the batch layer's own readers of the whole file."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
from api_synthetic import append_rows, append_text, open_folder, real_rows, template_lines

from api import live
from api.live import CursorError, RunsFile, decode_cursor, split_records
from api.replays import RunIndex
from espp_traffic.batch import parse_spec, write_statistics
from espp_traffic.batch.sink import (
    COMPARISON_CSV,
    RUNS_CSV,
    SUMMARY_CSV,
    read_runs,
    status_counts,
    write_atomic,
)

RAW = {
    "name": "live",
    "planners": ["cpf_cs", "espp_apf", "apf_fb"],
    "scenario": {"ego_speed_mps": [20.0, 24.0, 28.0, 32.0], "mu": [0.5, 0.8, 1.0]},
    "traces": "none",
}


def _records_as_served(out: Path) -> list[dict[str, Any]]:
    """What the unpaged ``/runs`` answers (``read_runs``, NaN as None)."""
    import math

    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
        for r in read_runs(out).to_dict(orient="records")
    ]


def _all_pages(f: RunsFile, limit: int) -> list[dict[str, Any]]:
    items: list[dict[str, Any]] = []
    start = f.header_end
    while True:
        rows, end = f.page(start, limit)
        assert len(rows) <= limit
        items += live.json_rows(f.header, [r for _, r in rows], f.path)
        if end >= f.offset:
            return items
        assert rows, "a page before the end has rows"
        start = end


def test_split_records_keeps_quoted_newlines_and_leaves_a_half_line() -> None:
    data = b'a,b\n1,"x\ny"\n2,z\n3,hal'
    records, end = split_records(data, 100)
    assert records == [(100, b"a,b"), (104, b'1,"x\ny"'), (112, b"2,z")]
    assert end == 116 and data[end - 100 :] == b"3,hal"
    assert split_records(b'1,"open\nstill', 0) == ([], 0)


def test_counts_follow_appends_and_equal_a_recount(tmp_path: Path) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, RAW)
    rows = real_rows(runs, 0, len(runs))
    for k in (3, 8, 21):  # errors, one with a quoted comma, quote and newline in its message
        rows[k] = {**rows[k], "status": "error", "error": 'boom, "it"\nbroke' if k == 8 else "x"}
    f = RunsFile(out, len(runs), runs.index_of)
    for lo, hi in ((0, 1), (1, 7), (7, 20), (20, len(rows))):
        append_rows(out, rows[lo:hi])
        f.refresh()
        failed = sum(r["status"] != "ok" for r in rows[:hi])
        assert (f.rows, f.failed) == status_counts(out) == (hi, failed)
    # a row being written is not counted until its newline comes
    half = "s00000-cpf_cs,half"
    append_text(out, half)
    f.refresh()
    assert f.rows == len(rows) and f.offset == (out / RUNS_CSV).stat().st_size - len(half)


def test_only_new_bytes_are_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, RAW)
    append_text(out, template_lines(runs, 0, 30))
    f = RunsFile(out, len(runs), runs.index_of)
    f.refresh()
    read: list[int] = []
    real_open = open

    class Counting:
        def __init__(self, fh: Any) -> None:
            self.fh = fh

        def __enter__(self) -> Counting:
            return self

        def __exit__(self, *exc: object) -> None:
            self.fh.close()

        def seek(self, pos: int) -> int:
            return int(self.fh.seek(pos))

        def read(self, n: int = -1) -> bytes:
            data = self.fh.read(n)
            read.append(len(data))
            return bytes(data)

    monkeypatch.setattr(live, "open", lambda *a, **k: Counting(real_open(*a, **k)), raising=False)
    f.refresh()
    assert sum(read) == 0  # nothing new: a stat, no read
    text = template_lines(runs, 30, 36)
    append_text(out, text)
    f.refresh()
    assert sum(read) == len(text.encode()) and f.rows == 36


def test_pages_list_every_row_once_in_order_and_leave_repeats_out(tmp_path: Path) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, RAW)
    rows = real_rows(runs, 0, len(runs))
    append_rows(out, rows[:20])
    append_rows(out, [rows[3]])  # a second row of s00001-cpf_cs: the first one wins
    append_rows(out, rows[20:])
    f = RunsFile(out, len(runs), runs.index_of)
    f.refresh()
    assert (f.rows, f.failed) == status_counts(out)
    expected = _records_as_served(out)
    assert len(expected) == len(runs)
    for limit in (1, 7, 36, 1000):
        assert _all_pages(f, limit) == expected


WITH_REFERENCES = {  # references and a swept planner parameter: their own columns and rows
    "name": "refs",
    "planners": ["espp_apf", "apf_fb"],
    "references": ["r157_cchd", "fsm"],
    "scenario": {"ego_speed_mps": [20.0, 26.0, 32.0]},
    "planner_params": {"apf.w1": [0.6, 0.9]},
    "traces": "none",
}


@pytest.mark.parametrize("raw", [RAW, WITH_REFERENCES], ids=["plain", "references"])
def test_running_tables_equal_the_batch_layers_statistics(tmp_path: Path, raw: dict) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, raw)
    rows = real_rows(runs, 0, len(runs))
    f = RunsFile(out, len(runs), runs.index_of)
    check = tmp_path / "check"
    for lo, hi in ((0, 5), (5, 6), (6, 23), (23, len(rows))):  # scenarios cut in the middle
        append_rows(out, rows[lo:hi])
        f.refresh()
        summary, comparison = f.tables()
        shutil.rmtree(check, ignore_errors=True)
        shutil.copytree(out, check)
        write_statistics(check)
        assert summary == (check / SUMMARY_CSV).read_bytes()
        assert comparison == (check / COMPARISON_CSV).read_bytes()


def test_cursors_name_the_problem(tmp_path: Path) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, RAW)
    append_text(out, template_lines(runs, 0, 10))
    f = RunsFile(out, len(runs), runs.index_of)
    f.refresh()
    _, end = f.page(f.header_end, 3)
    good = decode_cursor(f.cursor("a" * 32, end))
    assert f.check_cursor("a" * 32, good) == end
    for text in ("", "not-a-cursor", "eyJ2IjoyfQ"):  # the last: {"v":2}
        with pytest.raises(CursorError, match=r"^cursor: not a cursor"):
            decode_cursor(text)
    with pytest.raises(CursorError, match=r"^cursor: it was issued for another job"):
        f.check_cursor("b" * 32, good)
    inside = decode_cursor(f.cursor("a" * 32, end + 5))
    with pytest.raises(CursorError, match="is not where a row starts"):
        f.check_cursor("a" * 32, inside)
    past = decode_cursor(f.cursor("a" * 32, f.offset + 1))
    with pytest.raises(CursorError, match="is outside the rows"):
        f.check_cursor("a" * 32, past)
    # a resume rewrites the file (a new inode): old cursors are stale, counts start again
    write_atomic(out / RUNS_CSV, (out / RUNS_CSV).read_bytes())
    f.refresh()
    with pytest.raises(CursorError, match="was rewritten") as err:
        f.check_cursor("a" * 32, good)
    assert err.value.stale and f.rows == 10


def test_a_torn_record_is_named_where_rows_are_typed(tmp_path: Path) -> None:
    out = tmp_path / "job"
    runs = open_folder(out, RAW)
    lines = template_lines(runs, 0, 3).splitlines(keepends=True)
    lines[1] = lines[1].replace(",ok,", ",error,", 1)  # edited: the record check fails
    append_text(out, "".join(lines))
    f = RunsFile(out, len(runs), runs.index_of)
    f.refresh()
    rows, _ = f.page(f.header_end, 10)
    with pytest.raises(ValueError, match="s00000-espp_apf: its record_crc32 does not match"):
        live.json_rows(f.header, [r for _, r in rows], f.path)


def test_run_index_finds_ids_without_building_the_run_list(monkeypatch: pytest.MonkeyPatch) -> None:
    import espp_traffic.batch as batch
    import espp_traffic.batch.sampling as sampling

    def refuse(*_: Any) -> Any:
        raise AssertionError("the run list was built")

    monkeypatch.setattr(batch, "expand", refuse)
    monkeypatch.setattr(sampling, "expand", refuse)
    raw = {
        "name": "big",
        "planners": ["cpf_cs", "espp_apf"],
        "sampling": {"method": "random", "n": 500_000},
        "scenario": {"ego_speed_mps": {"dist": "uniform", "low": 20.0, "high": 35.0}},
    }
    spec = parse_spec(raw).model_dump(mode="json")
    index = RunIndex()
    assert index.find(spec, "h", "s499999-espp_apf") == 999_999
    assert index.find(spec, "h", "s500000-espp_apf") is None
    assert index.find(spec, "h", "s00000-nope") is None
    assert index.find(spec, "h", "s00001-cpf_cs") == 2


SALTELLI = {
    "name": "sobol",
    "planners": ["espp_apf"],
    "sampling": {"method": "saltelli", "n": 8},
    "scenario": {
        "backend": "harness",
        "ego_speed_mps": {"dist": "uniform", "low": 20.0, "high": 35.0},
        "mu": {"dist": "uniform", "low": 0.5, "high": 1.0},
    },
    "traces": "none",
}


def test_a_running_saltelli_job_gets_its_tables_without_the_sensitivity(tmp_path: Path) -> None:
    from api_synthetic import running_job

    from api import results
    from api.core.config import Settings
    from api.store import JobStore

    s = Settings(data_dir=tmp_path / "data")
    s.jobs_dir.mkdir(parents=True)
    store = JobStore(s.db_path)
    job = running_job(store, SALTELLI)
    out = s.jobs_dir / job.id
    runs = open_folder(out, SALTELLI)
    append_rows(out, real_rows(runs, 0, len(runs) // 2))
    summary = results.statistics_csv(s, job, SUMMARY_CSV)
    comparison = results.statistics_csv(s, job, COMPARISON_CSV)
    assert not list(tmp_path.rglob("sensitivity.csv"))  # no bootstrap while it runs
    check = tmp_path / "check"
    shutil.copytree(out, check)
    write_statistics(check)  # the final statistics: the tables, and the sensitivity
    assert (check / "sensitivity.csv").is_file()
    assert summary == (check / SUMMARY_CSV).read_bytes()
    assert comparison == (check / COMPARISON_CSV).read_bytes()
    store.close()
