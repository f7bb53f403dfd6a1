"""The layer rules of docs/architecture.md, checked on the source and in a fresh interpreter."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "espp_traffic"

#: The planner stack and what it may import beyond the standard library and itself.
PLANNER_STACK = ["road.py", "types.py", "vehicle", "control", "planning"]
ALLOWED_THIRD_PARTY = {"numpy", "scipy", "osqp"}
#: Project modules the planner stack must not reach (the layers above it).
FORBIDDEN_OWN = {
    "espp_traffic.sim",
    "espp_traffic.batch",
    "espp_traffic.harness",
    "espp_traffic.loop",
    "espp_traffic.runner",
    "espp_traffic.cli",
    "espp_traffic.paper",
}


def _sources(entries: list[str]) -> list[Path]:
    files: list[Path] = []
    for entry in entries:
        path = PACKAGE / entry
        files.extend(sorted(path.rglob("*.py")) if path.is_dir() else [path])
    return files


def _imports(path: Path, root: Path = PACKAGE.parent) -> set[str]:
    """Absolute module names imported anywhere in ``path`` (relative ones resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    parts = path.relative_to(root).with_suffix("").parts
    package = parts[:-1]  # a module's package; an __init__'s is the package itself
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(package[: len(package) - node.level + 1])
                if node.module:
                    names.add(".".join([*base, node.module]))
                else:  # from . import name: a sibling module (or a name of the package)
                    names.update(".".join([*base, alias.name]) for alias in node.names)
            elif node.module:
                names.add(node.module)
    return names


def test_the_import_scan_sees_relative_and_absolute_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "espp_traffic" / "sub"
    pkg.mkdir(parents=True)
    probe = pkg / "mod.py"
    probe.write_text(
        "import numpy as np\nfrom . import sibling\nfrom ..sim.world import SumoWorld\n"
        "def f():\n    import fastapi\n"
    )
    assert _imports(probe, root=tmp_path) == {
        "numpy",
        "espp_traffic.sub.sibling",
        "espp_traffic.sim.world",
        "fastapi",
    }


@pytest.mark.parametrize("path", _sources(PLANNER_STACK), ids=lambda p: p.name)
def test_planner_stack_imports_only_numpy_scipy_osqp(path: Path) -> None:
    stdlib = set(sys.stdlib_module_names)
    bad = []
    for name in _imports(path):
        top = name.split(".")[0]
        if top == "espp_traffic":
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN_OWN):
                bad.append(name)
        elif top not in stdlib and top not in ALLOWED_THIRD_PARTY and top != "__future__":
            bad.append(name)
    assert not bad, f"{path.relative_to(PACKAGE.parent)} imports {sorted(bad)}"


def test_only_sim_imports_libsumo() -> None:
    users = {
        str(p.relative_to(PACKAGE.parent))
        for p in PACKAGE.rglob("*.py")
        if any(n.split(".")[0] in ("libsumo", "traci") for n in _imports(p))
    }
    assert users and all(u.startswith("espp_traffic/sim/") for u in users), users


def test_a_harness_run_loads_neither_sumo_nor_the_web_stack() -> None:
    """In a fresh interpreter: the paper's scene end to end, then the loaded modules."""
    code = (
        "import json, sys\n"
        "from espp_traffic.runner import run_one\n"
        "from espp_traffic.schema import RunSpec, ScenarioParams\n"
        "out = run_one(RunSpec(run_id='a', planner='espp_apf', seed=1,"
        " scenario=ScenarioParams(backend='harness', ego_speed_mps=30.0)))\n"
        "mods = sorted({m.split('.')[0] for m in sys.modules})\n"
        "print(json.dumps({'status': out.result.status, 'safe_stop': out.result.safe_stop,"
        " 'modules': mods}))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["status"] == "ok" and report["safe_stop"] is True
    loaded = set(report["modules"])
    assert not loaded & {"libsumo", "traci", "fastapi", "uvicorn", "starlette", "dask"}
