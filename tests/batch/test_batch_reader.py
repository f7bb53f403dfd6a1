"""The one runs.csv reader: the statistics, the dashboard, the service and resume agree.

Hand-written results folders with known rows: a duplicated run id, a cell that
does not parse, a file written before a column existed.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from dashboards.build import load_results
from espp_traffic.batch import expand, read_runs, write_statistics
from espp_traffic.batch.sink import (
    RECORD_CHECK,
    RunsWriter,
    open_results_dir,
    read_rows,
    record_check,
    runs_columns,
    status_counts,
)
from espp_traffic.batch.spec import BatchSpec
from espp_traffic.schema import RunResult, scenario_columns

SPEC = BatchSpec(
    name="reader",
    planners=["cpf_cs", "espp_apf"],
    scenario={"backend": "harness", "ego_speed_mps": [20.0, 30.0]},
    traces="none",
)
RUNS = {rs.run_id: (i, rs) for i, rs in expand(SPEC)}


def row(run_id: str, *, collision: bool, safe_stop: bool, **extra: Any) -> dict[str, Any]:
    index, rs = RUNS[run_id]
    extra.setdefault("end_reason", "collision" if collision else "standstill")
    result = RunResult(**scenario_columns(rs), collision=collision, safe_stop=safe_stop, **extra)
    return result.model_dump() | {"scenario_index": index}


def write_folder(out: Path, rows: list[dict[str, Any]]) -> Path:
    open_results_dir(out, SPEC, len(RUNS))
    with RunsWriter(out) as writer:
        for r in rows:
            writer.append(r)
    return out


def edit_cell(out: Path, run_id: str, column: str, text: str) -> None:
    """Change one cell as a program would that also rewrites the record checks."""
    path = out / "runs.csv"
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = list(reader.fieldnames or [])
        rows = list(reader)
    assert header[-1] == RECORD_CHECK
    for r in rows:
        if r["run_id"] == run_id:
            r[column] = text
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            cells = [r[c] for c in header[:-1]]
            with_check = io.StringIO()
            csv.writer(with_check, lineterminator="\n").writerow(cells)
            w.writerow([*cells, record_check(with_check.getvalue()[:-1])])


def four_rows() -> list[dict[str, Any]]:
    return [
        row("s00000-cpf_cs", collision=False, safe_stop=True, min_ttc_s=1.5),
        row("s00000-espp_apf", collision=False, safe_stop=True),
        row("s00001-cpf_cs", collision=True, safe_stop=False, impact_speed_mps=4.0),
        row("s00001-espp_apf", collision=False, safe_stop=False),
    ]


def test_a_duplicated_run_id_reads_as_its_first_row_everywhere(tmp_path: Path) -> None:
    # the second s00000-cpf_cs row says collision: every reader must ignore it
    late = row("s00000-cpf_cs", collision=True, safe_stop=False, impact_speed_mps=9.0)
    out = write_folder(tmp_path / "r", [*four_rows(), late])

    runs = read_runs(out)
    assert list(runs["run_id"]) == list(RUNS)
    first = runs.set_index("run_id").loc["s00000-cpf_cs"]
    assert not first["collision"] and first["safe_stop"]
    assert math.isnan(first["impact_speed_mps"]) and first["min_ttc_s"] == 1.5

    write_statistics(out)
    summary = pd.read_csv(out / "summary.csv")
    cpf = summary[(summary["planner"] == "cpf_cs") & (summary["group"] == "all")].iloc[0]
    # cpf_cs: s00000 (first row: no collision) and s00001 (collision) -> 1 of 2
    assert (cpf["n"], cpf["collision_rate"], cpf["safe_stop_rate"]) == (2, 0.5, 0.5)

    data = load_results(out)  # the dashboard refused the folder before
    assert data.runs["run_id"] == list(RUNS)
    assert data.runs["collision"][0] is False and data.stale == []

    assert status_counts(out) == (4, 0)
    assert open_results_dir(out, SPEC, len(RUNS)) == set(RUNS)
    assert [r["run_id"] for r in read_rows(out)] == list(RUNS)


@pytest.mark.parametrize(
    ("column", "text", "expected"),
    [
        ("collision", "maybe", "True or False"),
        ("min_ttc_s", "soon", "a number"),
        ("seed", "1.5", "an integer"),
        ("status", "done", "one of ok, error"),
        ("backend", "", "one of harness, sumo"),
        ("gap_m", "", "a number"),  # not optional: an empty cell is not a value
    ],
)
def test_a_bad_cell_is_refused_by_every_reader_naming_run_and_column(
    tmp_path: Path, column: str, text: str, expected: str
) -> None:
    out = write_folder(tmp_path / "r", four_rows())
    edit_cell(out, "s00001-cpf_cs", column, text)
    message = rf"runs\.csv: run s00001-cpf_cs, column {column}: '{text}' is not {expected}"
    for reader in (read_runs, write_statistics, load_results, status_counts, read_rows):
        with pytest.raises(ValueError, match=message):
            reader(out)
    assert not (out / "summary.csv").exists()
    # resume repairs the file first: the bad row is dropped, to be run again
    assert open_results_dir(out, SPEC, len(RUNS)) == set(RUNS) - {"s00001-cpf_cs"}
    assert [r["run_id"] for r in read_rows(out)] == [r for r in RUNS if r != "s00001-cpf_cs"]


def test_columns_are_typed_from_the_schema(tmp_path: Path) -> None:
    rows = four_rows()
    rows[0]["sumo_collision"] = True
    out = write_folder(tmp_path / "r", rows)
    runs = read_runs(out)
    assert list(runs.columns) == runs_columns()
    assert runs["seed"].dtype == "int64" and runs["scenario_index"].tolist() == [0, 0, 1, 1]
    assert runs["collision"].dtype == bool and runs["collision"].tolist() == [
        False,
        False,
        True,
        False,
    ]
    assert runs["gap_m"].dtype == "float64" and runs["impact_speed_mps"].dtype == "float64"
    assert runs["impact_speed_mps"].isna().tolist() == [True, True, False, True]
    assert runs["sumo_collision"].tolist() == [True, None, None, None]
    assert runs["error"].tolist() == ["", "", "", ""]
    assert read_rows(out)[2]["impact_speed_mps"] == "4.0"


def _drop_column(out: Path, column: str) -> None:
    """The file as a version before ``column`` (and the record checks) wrote it."""
    frame = pd.read_csv(out / "runs.csv", dtype=str, keep_default_na=False)
    gone = [column, RECORD_CHECK] if RECORD_CHECK in frame.columns else [column]
    frame.drop(columns=gone).to_csv(out / "runs.csv", index=False)


def test_a_file_written_before_a_column_existed_loads_with_the_default(tmp_path: Path) -> None:
    rows = four_rows()
    out = write_folder(tmp_path / "r", rows)
    _drop_column(out, "min_ttc_s")  # optional: default None
    _drop_column(out, "safe_stop")  # default False
    runs = read_runs(out)
    assert runs["min_ttc_s"].isna().all() and not runs["safe_stop"].any()
    assert list(runs.columns) == runs_columns()
    assert read_rows(out)[0]["safe_stop"] == "False"
    write_statistics(out)  # the statistics of an older folder
    with pytest.raises(ValueError, match="other columns than this version writes"):
        open_results_dir(out, SPEC, len(RUNS))  # appending needs this version's columns


def test_a_missing_column_without_default_and_an_unknown_column_are_refused(
    tmp_path: Path,
) -> None:
    out = write_folder(tmp_path / "a", four_rows())
    _drop_column(out, "planner")
    with pytest.raises(ValueError, match=r"missing column\(s\) without a default: planner"):
        read_runs(out)
    out = write_folder(tmp_path / "b", four_rows())
    frame = pd.read_csv(out / "runs.csv", dtype=str, keep_default_na=False)
    frame = frame.drop(columns=[RECORD_CHECK])
    frame.assign(colour="red").to_csv(out / "runs.csv", index=False)
    with pytest.raises(ValueError, match=r"unknown column\(s\): colour"):
        read_runs(out)


def test_a_half_written_last_line_is_not_a_row(tmp_path: Path) -> None:
    out = write_folder(tmp_path / "r", four_rows())
    with (out / "runs.csv").open("a", encoding="utf-8") as fh:
        fh.write("s00009-cpf_cs,cpf_cs,12")  # killed in the middle of a write
    assert list(read_runs(out)["run_id"]) == list(RUNS)
    assert status_counts(out) == (4, 0)


def test_no_file_and_an_empty_file_are_no_runs(tmp_path: Path) -> None:
    assert read_runs(tmp_path).empty and list(read_runs(tmp_path).columns) == runs_columns()
    (tmp_path / "runs.csv").write_text("")
    assert read_rows(tmp_path) == [] and read_runs(tmp_path).empty


def test_a_row_of_another_width_or_without_run_id_is_refused_naming_its_line(
    tmp_path: Path,
) -> None:
    out = write_folder(tmp_path / "a", four_rows())
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    lines[2] = lines[2].rstrip("\n") + ",extra\n"  # the second run's row, file line 3
    (out / "runs.csv").write_text("".join(lines))
    with pytest.raises(ValueError, match="line 3 has another number of fields than the header"):
        read_runs(out)
    out = write_folder(tmp_path / "b", four_rows())
    edit_cell(out, "s00001-espp_apf", "run_id", "")
    with pytest.raises(ValueError, match="line 5: column run_id is empty"):
        read_rows(out)
