"""The cells of ``runs.csv``: its columns and their types, how a value is written and
read back, the record check and the atomic write (used by :mod:`~espp_traffic.batch.sink`
and :mod:`~espp_traffic.batch.store`, which re-exports them)."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import types
import typing
import zlib
from collections.abc import Container
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import ValidationError
from pydantic_core import PydanticUndefined

from espp_traffic.schema import RunResult

MANIFEST_JSON = "manifest.json"
RUNS_CSV = "runs.csv"
#: the last column of a ``runs.csv`` this version writes: CRC-32 (8 hex digits) of
#: the line before it (the other cells as written, comma-separated, without the comma)
RECORD_CHECK = "record_crc32"


def runs_columns() -> list[str]:
    """The columns of ``runs.csv``: ``RunResult.columns()`` then ``scenario_index``."""
    return [*RunResult.columns(), "scenario_index"]


def file_columns() -> list[str]:
    """The header of a ``runs.csv`` this version writes: :func:`runs_columns` and
    :data:`RECORD_CHECK`."""
    return [*runs_columns(), RECORD_CHECK]


def record_check(line: str) -> str:
    """The :data:`RECORD_CHECK` cell of a line whose other cells are ``line``
    (CSV-encoded, no trailing comma or newline)."""
    return f"{zlib.crc32(line.encode('utf-8')):08x}"


def _encode_cells(cells: list[str]) -> str:
    """``cells`` as one CSV record, as the writer writes it, without its newline."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)  # "\n" in a cell is quoted
    return buf.getvalue()[:-1]


def os_error_with_path(exc: OSError, path: Path | str) -> OSError:
    """``exc`` with ``path`` as its file name (a write on an open file names none)."""
    if exc.filename is not None:
        return exc
    out = type(exc)(exc.errno, exc.strerror or str(exc), str(path))
    out.__cause__ = exc
    return out


def write_atomic(path: Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all: a temporary file in the same
    folder, flushed and fsynced, then renamed over ``path`` (the folder fsynced too).

    On any failure the temporary file is removed and ``path`` is left as it was;
    an ``OSError`` names the file.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        with tmp.open("wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise os_error_with_path(exc, path) from exc
    with contextlib.suppress(OSError):  # the rename reaches the disk with its folder
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return path


def format_value(value: Any) -> str:
    """One CSV field: ``repr`` for floats (exact round trip), empty for ``None``."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    return str(value)


ColumnKind = Literal["str", "bool", "int", "float"]


@dataclass(frozen=True, slots=True)
class ColumnType:
    """How one ``runs.csv`` column reads: its kind, whether it may be empty, the
    values a ``Literal`` field allows (empty: any), the text of its default."""

    kind: ColumnKind
    nullable: bool
    choices: tuple[str, ...] = ()
    default: str | None = None  # None: the column is required


def _column_type(annotation: Any, default: Any) -> ColumnType:
    nullable = False
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = typing.get_args(annotation)
        nullable = type(None) in args
        (annotation,) = [a for a in args if a is not type(None)]
    text = None if default is PydanticUndefined else format_value(default)
    if typing.get_origin(annotation) is Literal:
        return ColumnType("str", nullable, tuple(map(str, typing.get_args(annotation))), text)
    for kind, py_type in (("str", str), ("bool", bool), ("int", int), ("float", float)):
        if annotation is py_type:
            return ColumnType(kind, nullable, (), text)  # type: ignore[arg-type]
    raise TypeError(f"RunResult: unsupported column type {annotation!r}")


def column_types() -> dict[str, ColumnType]:
    """The columns of ``runs.csv`` (:func:`runs_columns` order) and how each reads."""
    out = {
        name: _column_type(info.annotation, info.default)
        for name, info in RunResult.model_fields.items()
    }
    out["scenario_index"] = ColumnType("int", False)
    return out


_TRUE = frozenset({"true", "1"})
_FALSE = frozenset({"false", "0"})


def _parse_cell(cell: str, col: ColumnType) -> Any:
    """The typed value of one cell; ``ValueError`` (with what was expected) if it does
    not parse."""
    if cell == "" and (col.nullable or (col.kind == "str" and not col.choices)):
        return None if col.nullable else ""
    if col.kind == "str":
        if col.choices and cell not in col.choices:
            raise ValueError(f"one of {', '.join(col.choices)}")
        return cell
    if col.kind == "bool":
        low = cell.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ValueError("True or False")
    try:
        return int(cell) if col.kind == "int" else float(cell)
    except ValueError:
        raise ValueError("an integer" if col.kind == "int" else "a number") from None


def _check_cells(
    cells: list[str], header: list[str], types_: dict[str, ColumnType], seen: Container[str]
) -> tuple[str | None, dict[str, Any] | None]:
    """:func:`_check_line`'s reason, and for a good row its typed values (every column
    of this version, a later column the file lacks at its field's default), as
    :func:`read_runs` types them."""
    if len(cells) != len(header):
        return f"{len(cells)} fields for a header of {len(header)} (a torn line)", None
    checked = header[-1] == RECORD_CHECK
    if checked and record_check(_encode_cells(cells[:-1])) != cells[-1]:
        return "its record check does not match (a torn or edited line)", None
    row = dict(zip(header, cells, strict=True))
    run_id = row.get("run_id", "")
    if not run_id:
        return "column run_id is empty", None
    if run_id in seen:
        return "a second row of this run id", None
    typed: dict[str, Any] = {}
    for name, col in types_.items():
        if name not in row:  # a later column of an older file: its field's default
            continue
        try:
            typed[name] = _parse_cell(row[name], col)
        except ValueError as exc:
            return f"column {name}: {row[name]!r} is not {exc}", None
    scenario_index = typed.pop("scenario_index")
    try:
        RunResult.model_validate(typed)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        return (
            f"not a valid RunResult ({'.'.join(map(str, first['loc']))}: {first['msg']})",
            None,
        )
    if not typed["planner"]:
        return "column planner is empty", None
    typed["scenario_index"] = scenario_index
    full = {
        name: typed[name] if name in typed else _parse_cell(col.default or "", col)
        for name, col in types_.items()
    }
    return None, full
