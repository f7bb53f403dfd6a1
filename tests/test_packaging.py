"""The installable package: its package list, its data files, and a wheel run outside the tree.

The wheel test builds the wheel from a copy of the sources, installs it with
``--no-deps`` into a fresh virtual environment under ``tmp_path`` that sees
the project environment's third-party packages through a ``.pth`` path line
(a path line adds a folder to ``sys.path`` without processing the ``.pth``
files in it, so the editable install's import finder stays out), and runs a
SUMO run and a two-run batch with the installed ``espp-traffic`` from a
working folder outside the source tree. Each answer must equal the one the
source tree gives for the same command line.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from espp_traffic.resources import (
    NETWORKS_PACKAGE,
    PRESETS_PACKAGE,
    ResourceNotOnDiskError,
    networks_dir,
    package_folder,
    presets_dir,
)

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: what the wheel is built from (the package folders, the data folders, the metadata)
SOURCES = (
    "pyproject.toml",
    "README.md",
    "espp_traffic",
    "api",
    "dashboards",
    *("sumo_nets", "examples"),
)


def _wall_clock(column: str) -> bool:
    # runs.csv's record check covers the wall-clock cells of its line too
    return column in ("wall_s", "record_crc32") or column.startswith("planner_step_")


def test_every_package_of_the_source_tree_is_listed_in_pyproject() -> None:
    package_dir: dict[str, str] = SETUPTOOLS["package-dir"]
    # every folder holding Python code counts, so one that lacks its __init__.py fails too
    on_disk = {
        ".".join(module.parent.relative_to(REPO).parts)
        for top in ("espp_traffic", "api", "dashboards")
        for module in (REPO / top).rglob("*.py")
        if "__pycache__" not in module.parts
    }
    on_disk |= {
        name for name, folder in package_dir.items() if (REPO / folder / "__init__.py").is_file()
    }
    assert set(package_dir) == {NETWORKS_PACKAGE, PRESETS_PACKAGE}
    assert sorted(SETUPTOOLS["packages"]) == sorted(on_disk)


def test_the_data_packages_are_the_top_level_folders_with_their_files() -> None:
    assert networks_dir() == REPO / "sumo_nets"
    assert presets_dir() == REPO / "examples"
    for name in ("paper", "freeway3", "freeway12"):
        for suffix in (".nod.xml", ".edg.xml", ".typ.xml", ".netccfg", ".net.xml"):
            assert (networks_dir() / f"{name}{suffix}").is_file()
    assert {p.stem for p in presets_dir().glob("*.yaml")} == {
        "paper",
        "traffic-study",
        "lane-change-study",
        "r157-cutin",
        "exposure-study",
        "search-boundary",
        "search-grid",
        "search-boundary-gap-speed",
        "search-grid-gap-speed",
        "search-pilot-gap-speed",
        "search-pilot-gap-relspeed",
        "search-pilot-gap-latspeed",
        "search-pilot-mu-speed",
        "search-worst-case",
        "search-worst-case-lhs",
        "traffic-sensitivity",
    }


def test_a_package_imported_from_an_archive_is_a_typed_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive = tmp_path / "zipped.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("zipped_nets/__init__.py", "")
        zf.writestr("zipped_nets/paper.net.xml", "<net/>")
    monkeypatch.syspath_prepend(str(archive))
    with pytest.raises(ResourceNotOnDiskError, match="zipped_nets"):
        package_folder("zipped_nets")
    sys.modules.pop("zipped_nets", None)


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*") if "__pycache__" not in p.parts}


@pytest.mark.slow
@pytest.mark.sumo
def test_the_wheel_runs_sumo_and_a_batch_outside_the_source_tree(tmp_path: Path) -> None:
    # build the wheel from a copy, so the build leaves nothing in the source tree
    src = tmp_path / "src"
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    dist = tmp_path / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    _run(
        [
            *pip,
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(dist),
            str(src),
        ],
        tmp_path,
        dict(os.environ),
    )
    (wheel,) = dist.glob("espp_traffic-*.whl")

    # a fresh environment without pip; the project's pip installs the wheel into it
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, dict(os.environ))
    python = venv / "bin" / "python"
    _run(
        [*pip, "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)],
        tmp_path,
        dict(os.environ),
    )
    site = Path(
        _run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            tmp_path,
            dict(os.environ),
        ).strip()
    )
    # then it sees the project environment's third-party packages (a path line: the
    # .pth files there, the editable install's finder among them, are not processed)
    (site / "project-env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    installed = _files(site)

    work = tmp_path / "work"
    work.mkdir()
    env = {
        k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")
    }
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["ESPP_TRAFFIC_NET_CACHE"] = str(tmp_path / "net-cache")

    where = json.loads(
        _run(
            [
                str(python),
                "-c",
                "import json, sys, espp_traffic\n"
                "from espp_traffic.resources import networks_dir, presets_dir\n"
                "from espp_traffic.batch.spec import load_spec, preset_names\n"
                "for name in preset_names(): load_spec(name)\n"
                "print(json.dumps({'package': espp_traffic.__file__, 'nets': str(networks_dir()),"
                " 'presets': str(presets_dir()), 'names': preset_names(),"
                " 'editable': [m for m in sys.modules if '__editable__' in m]}))",
            ],
            work,
            env,
        )
    )
    assert Path(where["package"]).is_relative_to(site)
    assert Path(where["nets"]) == site / "espp_traffic" / "sumo_nets"
    assert Path(where["presets"]) == site / "espp_traffic" / "examples"
    assert where["names"] == [
        "exposure-study",
        "lane-change-study",
        "paper",
        "r157-cutin",
        "search-boundary",
        "search-boundary-gap-speed",
        "search-grid",
        "search-grid-gap-speed",
        "search-pilot-gap-latspeed",
        "search-pilot-gap-relspeed",
        "search-pilot-gap-speed",
        "search-pilot-mu-speed",
        "search-worst-case",
        "search-worst-case-lhs",
        "traffic-sensitivity",
        "traffic-study",
    ]
    assert where["editable"] == []

    # one SUMO run: the installed command and the source tree's give the same row
    args = ["run", "--json", "--ego-speed", "30"]
    row = json.loads(_run([str(venv / "bin" / "espp-traffic"), *args], work, env))
    source_cli = str(Path(sys.executable).parent / "espp-traffic")
    expected = json.loads(_run([source_cli, *args], REPO, dict(os.environ)))
    assert row["status"] == "ok" and row["backend"] == "sumo" and row["safe_stop"] is True
    assert {k: v for k, v in row.items() if not _wall_clock(k)} == {
        k: v for k, v in expected.items() if not _wall_clock(k)
    }

    # a batch of two runs (harness and SUMO) on a 3 m shoulder: the SUMO run's network
    # is built at run time, into the cache, never into the installation
    spec = work / "two.yaml"
    spec.write_text(
        "name: two\nplanners: [espp_apf]\nseed: 0\nsampling: {method: grid}\n"
        "scenario: {backend: [harness, sumo], ego_speed_mps: 30.0, shoulder_width_m: 3.0}\n"
        "traces: none\n",
        encoding="utf-8",
    )
    batch = ["batch", str(spec), "--workers", "1", "--quiet", "--out"]
    _run([str(venv / "bin" / "espp-traffic"), *batch, str(work / "out")], work, env)
    _run([source_cli, *batch, str(tmp_path / "expected")], REPO, dict(os.environ))
    runs = pd.read_csv(work / "out" / "runs.csv").set_index("run_id").sort_index()
    want = pd.read_csv(tmp_path / "expected" / "runs.csv").set_index("run_id").sort_index()
    assert list(runs["backend"]) == ["harness", "sumo"]
    assert (runs["status"] == "ok").all() and runs["safe_stop"].all()
    assert (runs["shoulder_width_m"] == 3.0).all()
    assert (runs["stop_y_m"] < 0.0).all() and (runs["stop_y_m"] > -3.0).all()  # on the shoulder
    keep = [c for c in want.columns if not _wall_clock(c)]
    pd.testing.assert_frame_equal(runs[keep], want[keep])
    assert list((tmp_path / "net-cache").glob("paper-sw3.0000-*/paper.net.xml"))
    assert _files(site) == installed
