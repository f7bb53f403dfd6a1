"""Planners registered in code, from real scripts run in a subprocess: a plain script
without a ``__main__`` guard, a planner in a module beside the script, a factory that
cannot be sent to the workers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd

PLANNER_CLASS = '''
from espp_traffic.planning import make_planner


class Cautious:
    """espp_apf under another name (the runs must match espp_apf's)."""

    def __init__(self):
        self._inner = make_planner("espp_apf")

    def reset(self, road, vehicle, config):
        return self._inner.reset(road, vehicle, config)

    def step(self, t_s, ego, obstacles):
        return self._inner.step(t_s, ego, obstacles)

    @property
    def last_record(self):
        return self._inner.last_record
'''

RUN = """
import sys
from espp_traffic.batch import parse_spec, run_batch

spec = parse_spec(
    {
        "name": "user-planner",
        "planners": ["cautious", "espp_apf"],
        "scenario": {"backend": "harness", "ego_speed_mps": 30.0},
    },
    "script",
)
outcome = run_batch(spec, sys.argv[1], workers=2)
frames = outcome.results()
print("rows", len(frames.runs), "failed", outcome.failed)
"""


def run_script(folder: Path, body: str, *extra: tuple[str, str]) -> subprocess.CompletedProcess:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in extra:
        (folder / name).write_text(textwrap.dedent(text), encoding="utf-8")
    script = folder / "study.py"
    script.write_text(textwrap.dedent(body), encoding="utf-8")
    return subprocess.run(
        [sys.executable, str(script), str(folder / "out")],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=600,
    )


def assert_cautious_matches_espp(out: Path) -> None:
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs["planner"]) == ["cautious", "espp_apf"]
    assert set(runs["status"]) == {"ok"}
    ours = runs[runs["planner"] == "cautious"].sort_values("ego_speed_mps")
    ref = runs[runs["planner"] == "espp_apf"].sort_values("ego_speed_mps")
    for col in ("collision", "safe_stop", "stop_x_m", "stop_y_m", "max_abs_steer_rad"):
        assert list(ours[col]) == list(ref[col]), col


def test_plain_script_without_main_guard_runs_its_planner(tmp_path: Path) -> None:
    body = (
        PLANNER_CLASS
        + "\nfrom espp_traffic.planning import register_planner\n"
        + 'register_planner("cautious", Cautious)\n'
        + RUN
    )
    done = run_script(tmp_path / "plain", body)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stdout.strip().splitlines() == ["rows 2 failed 0"]  # the script ran once
    assert_cautious_matches_espp(tmp_path / "plain" / "out")


def test_planner_registered_in_a_module_beside_the_script(tmp_path: Path) -> None:
    module = PLANNER_CLASS + "\nfrom espp_traffic.planning import register_planner\n"
    module += 'register_planner("cautious", Cautious)\n'
    done = run_script(
        tmp_path / "module", "import my_planners  # noqa: F401\n" + RUN, ("my_planners.py", module)
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert_cautious_matches_espp(tmp_path / "module" / "out")


def test_guarded_script_still_runs_once(tmp_path: Path) -> None:
    guarded = RUN.replace(
        "outcome = run_batch", "if __name__ == '__main__':\n    outcome = run_batch"
    )
    guarded = guarded.replace("\nframes =", "\n    frames =").replace("\nprint(", "\n    print(")
    body = PLANNER_CLASS + "\nfrom espp_traffic.planning import register_planner\n"
    body += 'register_planner("cautious", Cautious)\nprint("top level")\n' + guarded
    done = run_script(tmp_path / "guarded", body)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines() == ["top level", "rows 2 failed 0"]


def test_a_factory_the_workers_cannot_receive_fails_with_one_sentence(tmp_path: Path) -> None:
    body = (
        PLANNER_CLASS
        + "\nimport threading\nfrom espp_traffic.planning import register_planner\n"
        + "LOCK = threading.Lock()\n"
        + 'register_planner("cautious", lambda: (LOCK, Cautious())[1])\n'
        + RUN
    )
    done = run_script(tmp_path / "bad", body)
    assert done.returncode == 1
    assert done.stderr.count("Traceback") == 1  # the script's own, no worker's
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: planner: the planner 'cautious' registered in code ")
    assert last.endswith("register it from a module the workers can import")
    assert (
        not (tmp_path / "bad" / "out" / "runs.csv").exists()
        or len(pd.read_csv(tmp_path / "bad" / "out" / "runs.csv")) == 0
    )
