"""The workers' compiled kernels: one on-disk cache, shared, so a kernel is compiled once."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from espp_traffic.batch import BatchSpec, run_batch
from espp_traffic.batch import executor as ex
from espp_traffic.schema import RunResult, RunSpec, scenario_columns


def env_run(spec: RunSpec, *, trace: bool = False) -> Any:
    """A row, and the worker's NUMBA_CACHE_DIR written where the test asked."""
    out = Path(os.environ["ESPP_TEST_ENV_OUT"]) / f"{os.getpid()}.json"
    out.write_text(json.dumps({"NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR")}))
    return RunResult(**scenario_columns(spec), end_reason="standstill")


def test_nothing_is_set_when_numba_has_its_own_place(tmp_path: Path) -> None:
    assert ex.kernel_cache_env({"NUMBA_CACHE_DIR": str(tmp_path)}) == {}
    # this checkout is writable: numba's __pycache__ beside the package serves every worker
    assert os.access(Path(ex.__file__).resolve().parents[1], os.W_OK)
    assert ex.kernel_cache_env({}) == {}


def test_a_read_only_package_gets_a_shared_per_user_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = Path(ex.__file__).resolve().parents[1]
    real_access = os.access

    def access(path: Any, mode: int) -> bool:
        if Path(path).resolve().is_relative_to(package):
            return False  # as for a system-wide install
        return real_access(path, mode)

    monkeypatch.setattr(ex.os, "access", access)
    env = ex.kernel_cache_env({"XDG_CACHE_HOME": str(tmp_path / "cache")})
    assert env == {"NUMBA_CACHE_DIR": str(tmp_path / "cache" / ex.KERNEL_CACHE_NAME)}
    assert (tmp_path / "cache" / ex.KERNEL_CACHE_NAME).is_dir()
    # no writable user cache: a per-user folder in the temp dir
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setattr(ex.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    env = ex.kernel_cache_env({"XDG_CACHE_HOME": str(blocked)})  # a file: mkdir fails
    assert env == {
        "NUMBA_CACHE_DIR": str(tmp_path / "tmp" / f"{ex.KERNEL_CACHE_NAME}-{os.getuid()}")
    }


def test_every_worker_gets_the_kernel_cache_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "numba"
    seen = tmp_path / "seen"
    seen.mkdir()
    monkeypatch.setattr(ex, "kernel_cache_env", lambda: {"NUMBA_CACHE_DIR": str(cache)})
    monkeypatch.setenv("ESPP_TEST_ENV_OUT", str(seen))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    spec = BatchSpec(name="env", planners=["cpf_cs", "espp_apf"], traces="none")
    outcome = run_batch(spec, tmp_path / "out", workers=2, run_fn=env_run)
    assert outcome.done == 2 and outcome.failed == 0
    reports = [json.loads(p.read_text()) for p in seen.glob("*.json")]
    assert reports and all(r["NUMBA_CACHE_DIR"] == str(cache) for r in reports)
    assert "NUMBA_CACHE_DIR" not in os.environ  # the parent's own environment is left alone


def test_a_second_process_loads_the_kernel_from_that_folder(tmp_path: Path) -> None:
    """What the shared folder buys: the first process compiles, the next one loads."""
    pytest.importorskip("numba")
    src = tmp_path / "src"
    src.mkdir()
    (src / "kmod.py").write_text(
        textwrap.dedent(
            """
            from espp_traffic.kernels import kernel

            @kernel
            def poly(x):
                return 3.0 * x * x - 2.0 * x + 1.0
            """
        )
    )
    probe = textwrap.dedent(
        """
        import json, kmod
        value = kmod.poly(2.0)
        stats = kmod.poly.stats
        print(json.dumps({"value": value, "hits": sum(stats.cache_hits.values()),
                          "misses": sum(stats.cache_misses.values())}))
        """
    )
    env = {
        **{k: v for k, v in os.environ.items() if k != "ESPP_TRAFFIC_KERNELS"},
        "PYTHONPATH": str(src),
        "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
    }

    def run() -> dict[str, Any]:
        done = subprocess.run(
            [sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True
        )
        return json.loads(done.stdout.strip().splitlines()[-1])

    first, second = run(), run()
    assert first["value"] == second["value"] == 9.0  # 3*4 - 4 + 1
    assert (first["hits"], first["misses"]) == (0, 1)
    assert (second["hits"], second["misses"]) == (1, 0)
    assert any((tmp_path / "cache").rglob("*.nbi"))


_KERNEL_SOURCE = """
from espp_traffic.kernels import kernel

@kernel
def poly(x):
    return 3.0 * x * x - 2.0 * x + 1.0
"""


def _prepare_worker(src: str) -> None:
    """In a Dask worker: ``src`` importable; the package folder reads as not writable
    (as for a system-wide install)."""
    sys.path.insert(0, src)
    package = Path(ex.__file__).resolve().parents[1]
    real_access = os.access

    def access(path: Any, mode: int) -> bool:
        if Path(path).resolve().is_relative_to(package):
            return False
        return real_access(path, mode)

    ex.os.access = access  # type: ignore[assignment]


def kernel_probe_run(spec: RunSpec, *, trace: bool = False) -> Any:
    """A row; on the side, whether this worker loaded ``kmod.poly`` or compiled it."""
    import kmod  # the test's kernel module (_prepare_worker)

    value = kmod.poly(2.0)
    stats = kmod.poly.stats
    out = Path(os.environ["ESPP_TEST_ENV_OUT"]) / f"{os.getpid()}.json"
    report = {
        "value": value,
        "hits": sum(stats.cache_hits.values()),
        "misses": sum(stats.cache_misses.values()),
        "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR"),
    }
    out.write_text(json.dumps(report))
    return RunResult(**scenario_columns(spec), end_reason="standstill")


@pytest.mark.dask
def test_a_dask_worker_loads_the_kernel_the_first_process_compiled(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batch gives Dask workers the shared cache folder: a kernel compiled by one
    process is loaded, not compiled, by a worker on a read-only install."""
    pytest.importorskip("numba")
    distributed = pytest.importorskip("distributed")
    src = tmp_path / "src"
    src.mkdir()
    (src / "kmod.py").write_text(_KERNEL_SOURCE)
    xdg = tmp_path / "xdg"
    folder = xdg / ex.KERNEL_CACHE_NAME
    seen = tmp_path / "seen"
    seen.mkdir()
    # the first process compiles into the folder the rule names
    first_env = {k: v for k, v in os.environ.items() if k != "ESPP_TRAFFIC_KERNELS"}
    first_env |= {"PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(folder)}
    probe = (
        "import kmod; print(sum(kmod.poly.stats.cache_misses.values()) if kmod.poly(2.0) else 0)"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], env=first_env, capture_output=True, text=True, check=True
    )
    assert done.stdout.strip().splitlines()[-1] == "1"  # compiled there
    # a Dask worker started without NUMBA_CACHE_DIR, its package folder read-only
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv("ESPP_TRAFFIC_KERNELS", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    monkeypatch.setenv("ESPP_TEST_ENV_OUT", str(seen))
    with (
        distributed.LocalCluster(
            n_workers=1,
            processes=True,
            threads_per_worker=1,
            dashboard_address=None,
            silence_logs=40,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.run(_prepare_worker, str(src))
        spec = BatchSpec(name="dask-cache", planners=["cpf_cs"], traces="none")
        outcome = run_batch(
            spec, tmp_path / "out", scheduler=cluster.scheduler_address, run_fn=kernel_probe_run
        )
    assert outcome.done == 1 and outcome.failed == 0
    (report,) = [json.loads(p.read_text()) for p in seen.glob("*.json")]
    assert report["NUMBA_CACHE_DIR"] == str(folder)
    assert report["value"] == 9.0
    assert (report["hits"], report["misses"]) == (1, 0)  # loaded, not compiled again
