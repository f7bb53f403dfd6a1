"""The traffic study's comment says what resizing it does, and its numbers stay."""

from __future__ import annotations

import json
import re
from pathlib import Path

from espp_traffic.batch.sampling import expand
from espp_traffic.batch.spec import load_spec, spec_hash

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "traffic-study.yaml"


def comment_text(path: Path) -> str:
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.startswith("#")]
    return re.sub(r"\s+", " ", " ".join(ln.lstrip("# ") for ln in lines))


def first_scenario(n: int) -> dict[str, object]:
    spec = load_spec(SPEC)
    data = spec.model_dump(mode="json")
    data["sampling"]["n"] = n
    from espp_traffic.batch.spec import parse_spec

    runs = expand(parse_spec(data, "resized traffic study"))
    return runs[0][1].model_dump(mode="json")["scenario"]


def test_latin_hypercube_moves_scenario_zero_and_the_comment_says_so() -> None:
    # the fact: under the Latin hypercube, scenario 0 of n = 10 is not scenario 0 of n = 20
    assert first_scenario(10) != first_scenario(20)
    text = comment_text(SPEC)
    assert "keeps the smaller study's scenarios as its first ones" not in text
    assert "does not keep the smaller study's scenarios" in text
    assert "sampling: {method: sobol}" in text


def test_the_study_spec_is_the_one_of_the_committed_results() -> None:
    manifest = json.loads((ROOT / "docs/results/traffic-study/manifest.json").read_text())
    assert spec_hash(load_spec(SPEC)) == manifest["spec_hash"]
