"""Choosing the rows of a replay sample (hand-built rows)."""

from __future__ import annotations

import pytest

from espp_traffic.batch.replay import outcome, sample_run_ids


def _row(run_id, planner, status="ok", collision=False, safe_stop=False):
    return {
        "run_id": run_id,
        "planner": planner,
        "status": status,
        "collision": str(collision),
        "safe_stop": str(safe_stop),
    }


ROWS = [
    _row("a1", "a", collision=True),
    _row("a2", "a", collision=True),
    _row("a3", "a", safe_stop=True),
    _row("a4", "a", status="error"),
    _row("b1", "b", collision=True),
    _row("b2", "b"),
    _row("b3", "b", safe_stop=True),
    _row("b4", "b", safe_stop=True),
]
BY_ID = {r["run_id"]: r for r in ROWS}


def test_outcomes_of_stored_rows():
    assert [outcome(r) for r in ROWS] == [
        "collision",
        "collision",
        "safe_stop",
        "error",
        "collision",
        "other",
        "safe_stop",
        "safe_stop",
    ]


def test_a_small_sample_takes_both_planners_and_two_outcomes():
    chosen = sample_run_ids(ROWS, 2, seed=4)
    assert {BY_ID[i]["planner"] for i in chosen} == {"a", "b"}
    assert len({outcome(BY_ID[i]) for i in chosen}) == 2


def test_a_sample_of_the_strata_count_has_one_run_of_each():
    strata = {(r["planner"], outcome(r)) for r in ROWS}
    chosen = sample_run_ids(ROWS, len(strata), seed=1)
    assert sorted((BY_ID[i]["planner"], outcome(BY_ID[i])) for i in chosen) == sorted(strata)


def test_a_large_sample_is_every_row_once_and_the_seed_decides():
    assert sorted(sample_run_ids(ROWS, 100, seed=0)) == sorted(BY_ID)
    assert sample_run_ids(ROWS, 5, seed=7) == sample_run_ids(ROWS, 5, seed=7)
    assert len({tuple(sample_run_ids(ROWS, 5, seed=s)) for s in range(10)}) > 1
    with pytest.raises(ValueError, match="sample"):
        sample_run_ids(ROWS, 0)
