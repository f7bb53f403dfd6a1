"""The columnar store (runs.store/) and its run index against runs.csv read the old way.

The independent answer is the whole-file reader as it was before the store (kept
verbatim below: csv.DictReader over the file's text), and numpy's SeedSequence for the
vectorised seeds. Folders are written by the batch's own writer (RunsWriter), then
appended to, torn, edited and rewritten by hand as a crash or a program would.
"""

from __future__ import annotations

import csv
import io
import json
import math
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from espp_traffic.batch import expand
from espp_traffic.batch import store as st
from espp_traffic.batch.replay import ResultsFolder
from espp_traffic.batch.sampling import (
    BatchRuns,
    _column_from_units,
    _from_unit,
    _same_model,
    run_seed,
    run_seeds,
)
from espp_traffic.batch.sink import (
    RECORD_CHECK,
    RUNS_CSV,
    RunsWriter,
    _complete_text,
    _encode_cells,
    _parse_cell,
    column_types,
    find_row,
    iter_runs,
    open_results_dir,
    read_rows,
    read_runs,
    record_check,
    repair_runs,
    status_counts,
)
from espp_traffic.batch.spec import PLANNER_PARAM_DOMAIN, BatchSpec, Choice, Normal, Uniform
from espp_traffic.batch.stats import compute_statistics
from espp_traffic.schema import RunResult, RunSpec, scenario_columns

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "docs" / "results" / "traffic-study"

SPEC = BatchSpec(
    name="store",
    planners=["cpf_cs", "espp_apf"],
    scenario={"backend": "harness", "ego_speed_mps": {"dist": "uniform", "low": 20, "high": 30}},
    sampling={"method": "lhs", "n": 40},
    traces="none",
)
RUNS = {rs.run_id: (i, rs) for i, rs in expand(SPEC)}


# ----------------------------------------------------------------- the reference reader
# runs.csv read whole, as the reader did before the store (verbatim but for the names).


def reference_rows(out_dir: Path) -> tuple[list[dict[str, str]], list[dict[str, Any]]]:
    path = Path(out_dir) / RUNS_CSV
    if not path.is_file():
        return [], []
    text = _complete_text(path)
    if not text:
        return [], []
    reader = csv.DictReader(io.StringIO(text))
    header = list(reader.fieldnames or [])
    checked = bool(header) and header[-1] == RECORD_CHECK
    if checked:
        header = header[:-1]
    types_ = column_types()
    fill = {
        n: col.default for n, col in types_.items() if n not in header and col.default is not None
    }
    raw_rows: list[dict[str, str]] = []
    typed_rows: list[dict[str, Any]] = []
    seen: set[str] = set()
    for line, row in enumerate(reader, start=2):
        if None in row or any(v is None for v in row.values()):
            raise ValueError(f"{path}: line {line} has another number of fields than the header")
        if checked:
            check = row.pop(RECORD_CHECK)
            if record_check(_encode_cells([row[c] for c in header])) != check:
                raise ValueError(f"{path}: line {line}: its {RECORD_CHECK} does not match")
        run_id = row.get("run_id", "")
        if run_id in seen:
            continue
        seen.add(run_id)
        cells = {name: row[name] if name in row else fill[name] for name in types_}
        typed = {name: _parse_cell(cells[name], col) for name, col in types_.items()}
        raw_rows.append(cells)
        typed_rows.append(typed)
    return raw_rows, typed_rows


def reference_frame(out_dir: Path) -> pd.DataFrame:
    typed_rows = reference_rows(out_dir)[1]
    columns: dict[str, Any] = {}
    for name, col in column_types().items():
        values = [r[name] for r in typed_rows]
        if col.kind == "float":
            columns[name] = pd.Series(
                [math.nan if v is None else v for v in values], dtype="float64"
            )
        elif col.kind == "int" and not col.nullable:
            columns[name] = pd.Series(values, dtype="int64")
        elif col.kind == "bool" and not col.nullable:
            columns[name] = pd.Series(values, dtype="bool")
        else:
            columns[name] = pd.Series(values, dtype="object")
    return pd.DataFrame(columns)


def assert_same_frame(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    assert list(a.dtypes) == list(b.dtypes)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    for c in a.columns:  # object columns: the same Python values (None stays None)
        if a[c].dtype == object:
            assert a[c].tolist() == b[c].tolist(), c


# ----------------------------------------------------------------- folders


def row(run_id: str, k: int) -> dict[str, Any]:
    index, rs = RUNS[run_id]
    collision = k % 3 == 0
    result = RunResult(
        **scenario_columns(rs),
        collision=collision,
        safe_stop=k % 3 == 1,
        end_reason="collision" if collision else "standstill",
        min_ttc_s=None if k % 4 == 0 else 0.5 + k / 7,
        status="error" if k % 11 == 5 else "ok",
    )
    return result.model_dump() | {"scenario_index": index}


def all_rows() -> list[dict[str, Any]]:
    return [row(rid, k) for k, rid in enumerate(RUNS)]


def write_folder(out: Path, rows: list[dict[str, Any]], sync_rows: int = 7) -> Path:
    open_results_dir(out, SPEC, len(RUNS))
    with RunsWriter(out, sync_rows=sync_rows) as writer:
        for r in rows:
            writer.append(r)
    return out


def append_lines(out: Path, rows: list[dict[str, Any]]) -> None:
    """Lines a writer flushed to runs.csv before a kill left the store behind."""
    from espp_traffic.batch.sink import format_row

    with (out / RUNS_CSV).open("a", newline="", encoding="utf-8") as fh:
        for r in rows:
            line = _encode_cells(list(format_row(r).values()))
            fh.write(f"{line},{record_check(line)}\n")


def check_readers(out: Path) -> None:
    """Every reader gives what the whole-file reference gives."""
    ref = reference_frame(out)
    assert_same_frame(read_runs(out), ref)
    chunks = list(iter_runs(out, chunk_rows=5))
    assert all(len(c) <= 5 for c in chunks)
    joined = pd.concat(chunks, ignore_index=True) if chunks else read_runs(out)
    assert_same_frame(joined, ref)
    raw = reference_rows(out)[0]
    assert read_rows(out) == raw
    assert status_counts(out) == (len(raw), sum(r["status"] != "ok" for r in raw))
    by_id = {r["run_id"]: r for r in raw}
    for rid in RUNS:
        assert find_row(out, rid) == by_id.get(rid)
    assert find_row(out, "s99999-cpf_cs") is None


# ----------------------------------------------------------------- store and index


def test_a_written_folder_has_a_store_that_reads_as_runs_csv(tmp_path: Path) -> None:
    out = write_folder(tmp_path / "r", all_rows())
    state = st.current_state(out)
    assert state is not None and len(state.parts) == math.ceil(len(RUNS) / 7)
    assert state.rows == len(RUNS) and state.covered == (out / RUNS_CSV).stat().st_size
    check_readers(out)
    # the index holds every run's row and the byte offset of its line
    text = (out / RUNS_CSV).read_bytes()
    for rid in RUNS:
        found = st.locate(out, rid)
        assert found is not None
        offset = found[1]
        assert text[offset:].startswith(rid.encode() + b",")
        assert offset == 0 or text[offset - 1 : offset] == b"\n"


def test_the_committed_study_reads_as_before_and_gets_no_store() -> None:
    before = sorted(p.name for p in STUDY.iterdir())
    assert_same_frame(read_runs(STUDY), reference_frame(STUDY))
    assert sorted(p.name for p in STUDY.iterdir()) == before  # readers write nothing


def test_rows_after_the_store_are_read_from_runs_csv_and_added_once(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:30])
    append_lines(out, rows[30:50])  # a kill between the csv append and the store's update
    state = st.current_state(out)
    assert state is not None and state.rows == 30
    check_readers(out)
    state = st.sync_store(out)
    assert state is not None and state.rows == 50
    assert state.covered == (out / RUNS_CSV).stat().st_size
    check_readers(out)
    st.sync_store(out)  # again: nothing to add, nothing added twice
    assert st.current_state(out).rows == 50  # type: ignore[union-attr]
    check_readers(out)


def test_a_half_written_line_is_not_stored(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:20])
    with (out / RUNS_CSV).open("a", encoding="utf-8") as fh:
        fh.write("s00030-cpf_cs,cpf_cs,12")
    state = st.sync_store(out)
    assert state is not None and state.rows == 20
    check_readers(out)
    done = open_results_dir(out, SPEC, len(RUNS))  # resume drops the half line
    assert set(done) == {r["run_id"] for r in rows[:20]}


def test_a_duplicate_run_id_keeps_its_first_row(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:10])
    other = dict(rows[3], collision=not rows[3]["collision"])  # the same id, another row
    append_lines(out, [other, rows[10]])
    check_readers(out)
    st.sync_store(out)
    check_readers(out)
    assert find_row(out, rows[3]["run_id"]) == reference_rows(out)[0][3]


def test_a_rewritten_runs_csv_is_not_read_from_the_stale_store(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows)
    # a program rewrites the file with one row fewer and another value (checks redone)
    path = out / RUNS_CSV
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    header, body = lines[0], lines[1:]
    del body[12]
    cells = next(csv.reader([body[40]]))
    cells[header.split(",").index("gap_m")] = "17.25"
    line = _encode_cells(cells[:-1])
    body[40] = f"{line},{record_check(line)}\n"
    path.write_text(header + "".join(body), encoding="utf-8")
    state = st.current_state(out)
    assert state is not None and state.rows < len(RUNS)  # the parts from the change on are out
    check_readers(out)
    assert read_runs(out)["gap_m"].iloc[40] == 17.25
    st.sync_store(out)
    assert st.current_state(out).rows == len(RUNS) - 1  # type: ignore[union-attr]
    check_readers(out)


def test_a_part_written_before_a_crash_but_not_in_the_state_is_ignored(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:21], sync_rows=7)
    sdir = st.store_dir(out)
    saved_state = (sdir / st.STATE_JSON).read_text(encoding="utf-8")
    saved_index = np.load(sdir / st.INDEX_NPY).copy()
    append_lines(out, rows[21:28])
    st.sync_store(out)  # writes the part and the index, then the state ...
    (sdir / st.STATE_JSON).write_text(saved_state, encoding="utf-8")  # ... which is lost
    assert not np.array_equal(np.load(sdir / st.INDEX_NPY), saved_index)
    state = st.current_state(out)
    assert state is not None and state.rows == 21
    done = open_results_dir(out, SPEC, len(RUNS))  # rebuilt from runs.csv: nothing lost
    assert set(done) == {r["run_id"] for r in rows[:28]}
    assert st.current_state(out).rows == 28  # type: ignore[union-attr]
    check_readers(out)


def test_resume_gives_the_done_runs_from_the_index(tmp_path: Path) -> None:
    rows = all_rows()
    kept = [r for k, r in enumerate(rows) if k % 5 != 2]
    out = write_folder(tmp_path / "r", kept)
    done = open_results_dir(out, SPEC, len(RUNS))
    assert isinstance(done, st.DoneRuns)
    expected = {r["run_id"] for r in kept}
    assert done == expected and len(done) == len(expected) and set(done) == expected
    assert "s00000-cpf_cs" in done and "s00001-cpf_cs" not in done and "nope" not in done
    runs = BatchRuns(SPEC)
    assert list(runs.iter_missing(done)) == list(runs.iter_missing(expected))
    assert st.count_done(runs, done) == st.count_done(runs, expected) == len(expected)


def test_resume_checks_only_the_lines_after_the_store(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:30])
    append_lines(out, rows[30:34])
    with (out / RUNS_CSV).open("a", encoding="utf-8") as fh:  # an edited line after them
        line = _encode_cells(["s00039-cpf_cs", *(["x"] * 5)])
        fh.write(f"{line},{record_check(line)}\n")
    dropped = repair_runs(out)
    assert [d.run_id for d in dropped] == ["s00039-cpf_cs"]
    assert dropped[0].line == 2 + 34  # numbered as in the whole file
    done = open_results_dir(out, SPEC, len(RUNS))
    assert set(done) == {r["run_id"] for r in rows[:34]}
    check_readers(out)


def test_statistics_from_the_store_equal_those_of_the_csv_alone(tmp_path: Path) -> None:
    out = write_folder(tmp_path / "r", all_rows())
    plain = tmp_path / "plain"
    plain.mkdir()
    for name in ("manifest.json", RUNS_CSV):
        shutil.copy(out / name, plain / name)
    s1, c1 = compute_statistics(out)
    s2, c2 = compute_statistics(plain)
    assert s1.to_csv(index=False) == s2.to_csv(index=False)
    assert c1.to_csv(index=False) == c2.to_csv(index=False)


def test_replay_finds_rows_through_the_index(tmp_path: Path) -> None:
    rows = all_rows()
    out = write_folder(tmp_path / "r", rows[:50])
    folder = ResultsFolder.open(out)
    by_id = {r["run_id"]: r for r in reference_rows(out)[0]}
    assert folder.rows.get("s00003-espp_apf") == by_id["s00003-espp_apf"]
    assert folder.rows.get("s00039-espp_apf") is None  # a run of the batch without a row
    assert dict(folder.rows) == by_id


def test_a_folder_without_a_manifest_spec_is_stored_without_an_index(tmp_path: Path) -> None:
    out = write_folder(tmp_path / "r", all_rows()[:12])
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    del manifest["spec"]
    (out / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    state = st.sync_store(out)
    assert state is not None and state.n_index is None and state.rows == 12
    check_readers(out)


# ----------------------------------------------------------------- faster expansion


def test_vectorised_seeds_are_seedsequences_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    masters = [0, 1, 42, 2**31 - 1, 2**32 - 1, 2**32, 2**64 + 3, 2**127 + 9, 2**200 + 1]
    masters += [int(x) for x in rng.integers(0, 2**63 - 1, 6)]
    for master in masters:
        start = int(rng.integers(0, 2**32 - 200))
        for lo, hi in ((0, 50), (start, start + 100), (2**32 - 3, 2**32 + 2)):
            got = run_seeds(master, lo, hi)
            expected = [
                int(
                    np.random.SeedSequence(master, spawn_key=(2, i)).generate_state(
                        1, dtype=np.uint32
                    )[0]
                    >> 1
                )
                for i in range(lo, hi)
            ]
            assert got.tolist() == expected, (master, lo)
            assert got.tolist() == [run_seed(master, i) for i in range(lo, hi)]


def test_dimension_columns_equal_the_scalar_inverse_cdfs() -> None:
    rng = np.random.default_rng(3)
    units = np.concatenate([rng.random(2000), [0.0, 1.0 - 2**-53, 0.5]])
    entries = [
        Uniform(dist="uniform", low=0.1, high=0.75),
        Uniform(dist="uniform", low=20, high=35),
        Normal(dist="normal", mean=0.3, sd=0.1, low=0.05, high=0.9),
        Choice(dist="choice", values=[1.0, 2.5, 4.0]),
        [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4],
    ]
    for entry in entries:
        assert _column_from_units(entry, PLANNER_PARAM_DOMAIN, units) == [
            _from_unit(entry, PLANNER_PARAM_DOMAIN, float(u)) for u in units
        ]


@pytest.mark.parametrize("method", ["lhs", "random", "sobol", "grid"])
def test_runs_built_without_validation_are_the_validated_ones(method: str) -> None:
    rnd = random.Random(method)
    scenario: dict[str, Any] = {"backend": "harness"}
    if method == "grid":
        scenario |= {"ego_speed_mps": [20.0, 25.0, 31.5], "mu": [0.5, 0.8]}
    else:
        scenario |= {
            "ego_speed_mps": {"dist": "uniform", "low": 20, "high": 20 + rnd.uniform(1, 15)},
            "gap_m": {"dist": "normal", "mean": 15.0, "sd": 4.0, "low": 5.0, "high": 30.0},
            "mu": {"dist": "choice", "values": [0.45, 0.6, 0.8]},
        }
    spec = BatchSpec(
        name="fast",
        planners=["cpf_cs", "espp_apf"],
        scenario=scenario,
        sampling={"method": method} if method == "grid" else {"method": method, "n": 37},
        seed=rnd.randrange(2**40),
        traces="none",
    )
    for _, rs in BatchRuns(spec):
        validated = RunSpec.model_validate(rs.model_dump())
        assert _same_model(rs, validated)
        assert rs.model_dump_json() == validated.model_dump_json()


# ----------------------------------------------------------------- the columnar conversion


def _stored_frame(out: Path) -> pd.DataFrame:
    import pyarrow as pa

    state = st.current_state(out)
    assert state is not None
    tables = list(st.iter_store_tables(out, state))
    return st.frame_from_table(pa.concat_tables(tables)) if tables else read_runs(out).iloc[:0]


def _convert(out: Path, monkeypatch: pytest.MonkeyPatch, min_lines: int) -> tuple[Any, int]:
    """The store built from runs.csv alone, with blocks of ``min_lines`` lines or more
    going the columnar way; also how many blocks did."""
    used = []
    real = st._fast_block

    def counting(*args: Any) -> Any:
        got = real(*args)
        used.append(got is not None)
        return got

    monkeypatch.setattr(st, "FAST_MIN_LINES", min_lines)
    monkeypatch.setattr(st, "_fast_block", counting)
    st.remove_store(out)
    state = st.sync_store(out)
    return state, sum(used)


def _quoted_rows() -> list[dict[str, Any]]:
    rows = all_rows()
    for k, r in enumerate(rows):  # a JSON cell with commas is written quoted
        if k % 3 == 0:
            r["planner_params"] = json.dumps({"k_a": 0.5 + k, "k_b": 2.0})
    return rows


def test_the_columnar_conversion_stores_what_the_line_by_line_one_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = write_folder(tmp_path / "r", _quoted_rows())
    slow_state, fast_used = _convert(out, monkeypatch, 10**9)
    assert fast_used == 0
    slow = _stored_frame(out)
    fast_state, fast_used = _convert(out, monkeypatch, 1)
    assert fast_used == 1
    assert fast_state.parts == slow_state.parts  # the same byte range, rows and CRC-32
    assert_same_frame(_stored_frame(out), slow)
    assert_same_frame(slow, reference_frame(out))
    check_readers(out)


@pytest.mark.parametrize(
    "damage",
    ["edited cell", "bad value", "blank line", "outcome of an error row", "duplicate id"],
)
def test_a_block_with_a_bad_line_is_converted_line_by_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, damage: str
) -> None:
    rows = _quoted_rows()
    out = write_folder(tmp_path / "r", rows[:20])
    if damage == "duplicate id":
        append_lines(out, [dict(rows[4], gap_m=99.0), *rows[20:]])
    elif damage == "outcome of an error row":
        append_lines(out, [dict(rows[20], status="error", outcome="collision"), *rows[21:]])
    else:
        append_lines(out, rows[20:])
    path = out / RUNS_CSV
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    if damage == "edited cell":  # the record check no longer matches
        lines[25] = lines[25].replace("harness", "sumo", 1)
    elif damage == "bad value":  # a cell that does not parse, its check redone
        cells = next(csv.reader([lines[25]]))
        cells[lines[0].split(",").index("seed")] = "1.5"
        line = _encode_cells(cells[:-1])
        lines[25] = f"{line},{record_check(line)}\n"
    elif damage == "blank line":
        lines.insert(25, "\n")
    path.write_text("".join(lines), encoding="utf-8")
    slow_state, _ = _convert(out, monkeypatch, 10**9)
    slow = _stored_frame(out)
    fast_state, fast_used = _convert(out, monkeypatch, 1)
    assert fast_used == (1 if damage == "duplicate id" else 0)
    assert fast_state.parts == slow_state.parts
    assert_same_frame(_stored_frame(out), slow)
    if damage == "duplicate id":
        assert fast_state.rows == len(RUNS)
    else:  # the store ends before the bad line; readers read the rest from runs.csv
        assert fast_state.rows < len(RUNS)


def test_a_writer_checks_the_last_part_between_its_updates(tmp_path: Path) -> None:
    rows = all_rows()
    out = tmp_path / "r"
    open_results_dir(out, SPEC, len(RUNS))
    with RunsWriter(out, sync_rows=5) as writer:
        for r in rows[:20]:
            writer.append(r)
        # another program drops the last stored line while the writer is open
        path = out / RUNS_CSV
        lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
        path.write_text("".join(lines[:-1]), encoding="utf-8")
        for r in rows[20:30]:
            writer.append(r)
    state = st.current_state(out)
    assert state is not None and state.covered == (out / RUNS_CSV).stat().st_size
    assert state.rows == 29
    check_readers(out)
