"""The SUMO replay bundle, played by the ``sumo`` binary; trace and FCD through the transform."""

from __future__ import annotations

import json
import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
import sumo

from espp_traffic.batch.executor import run_batch
from espp_traffic.batch.sink import read_rows
from espp_traffic.batch.spec import BatchSpec
from espp_traffic.cli import main as cli_main
from espp_traffic.export.sumo_bundle import CONFIG, FCD, INFO, TRACE, VTYPES, bundle_run
from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.sim.convert import planner_to_sumo
from espp_traffic.sim.network import Frame
from espp_traffic.sim.options import SumoOptions
from espp_traffic.sim.traffic import CUTTER_TYPE, EGO_TYPE, TRAFFIC_TYPE

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

SUMO = Path(sumo.SUMO_HOME) / "bin" / "sumo"
SPEC = RunSpec(
    run_id="bundle-run",
    planner="espp_apf",
    seed=3,
    scenario=ScenarioParams(backend="sumo", traffic_vph=900.0, mu=0.75),
)


def _fcd(path: Path) -> dict[tuple[float, str], tuple[float, float, float]]:
    """(time, id) -> (x, y, angle) of an FCD file."""
    out = {}
    for ts in ET.parse(path).getroot().iter("timestep"):
        t = round(float(ts.get("time")), 3)
        for v in ts.iter("vehicle"):
            out[(t, v.get("id"))] = (float(v.get("x")), float(v.get("y")), float(v.get("angle")))
    return out


def _play(bundle: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(SUMO), "-c", str(bundle / CONFIG), "--fcd-output", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("bundle")
    out, written = bundle_run(SPEC, out_dir)
    assert out.result.status == "ok", out.result.error
    return out, written


def test_sumo_plays_the_bundle_to_its_end_and_every_vehicle_follows_its_record(bundle, tmp_path):
    out, b = bundle
    played = tmp_path / "played.xml"
    proc = _play(b.directory, played)
    assert proc.returncode == 0, proc.stderr
    recorded, replayed = _fcd(b.directory / FCD), _fcd(played)
    ids = {vid for _, vid in recorded}
    assert {"ego", "cutter"} <= ids and len(ids) > 5  # traffic too
    assert {vid for _, vid in replayed} == ids
    # every recorded pose is replayed at its own step (FCD rounds to 0.01 m)
    missing = [k for k in recorded if k not in replayed]
    assert not missing, missing[:5]
    for vid in ("ego", "cutter"):
        for key, (x, y, _) in recorded.items():
            if key[1] == vid:
                assert replayed[key][:2] == pytest.approx((x, y), abs=0.011), key
    # the replay ends one step after the last record, as the bundle says
    last = max(t for t, _ in replayed)
    assert last == pytest.approx(b.end_s - b.step_length_s, abs=1e-6)
    assert out.result.sim_time_s is not None


def test_the_fcd_alone_names_types_only_the_bundle_defines(bundle, tmp_path):
    """The bug the bundle fixes: SUMO refuses the FCD without the run's vTypes."""
    _, b = bundle
    net = b.directory / "network.net.xml"
    cmd = [str(SUMO), "-n", str(net), "--device.fcd-replay.files", str(b.directory / FCD)]
    bare = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert bare.returncode != 0 and "Unknown vType" in bare.stderr
    types = {t.get("id") for t in ET.parse(b.directory / VTYPES).getroot().iter("vType")}
    assert types == {EGO_TYPE, CUTTER_TYPE, TRAFFIC_TYPE}
    with_types = subprocess.run(
        [*cmd, "-a", str(b.directory / VTYPES), "--end", f"{b.end_s}"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert with_types.returncode == 0, with_types.stderr


def test_trace_and_fcd_points_agree_through_the_documented_transform(bundle):
    """docs/results-schema.md: planner frame (centre) -> SUMO frame (front bumper), times."""
    _, b = bundle
    info = json.loads((b.directory / INFO).read_text())
    frame = Frame(info["frame_x_offset_m"], info["frame_y_offset_m"])
    fcd = _fcd(b.directory / FCD)
    trace = pd.read_csv(b.directory / TRACE)
    checked = {"ego": 0, "cutter": 0, "traffic": 0}
    worst = dict.fromkeys(checked, 0.0)
    for r in trace.itertuples():
        t_fcd = r.t_s + info["time_offset_s"]
        steps = t_fcd / b.step_length_s
        if abs(steps - round(steps)) > 1e-6:
            continue  # between two SUMO steps: no FCD record
        key = (round(round(steps) * b.step_length_s, 3), r.vehicle_id)
        xs, ys, angle = planner_to_sumo(frame, r.x_m, r.y_m, r.heading_rad, r.length_m)
        x, y, a = fcd[key]
        assert (x, y) == pytest.approx((xs, ys), abs=0.006), (key, r)
        worst[r.role] = max(worst[r.role], abs(math.remainder(a - angle, 360.0)))
        checked[r.role] += 1
    assert checked["ego"] > 10 and checked["cutter"] > 10 and checked["traffic"] > 0, checked
    assert max(worst.values()) < 0.05, worst


def test_a_stored_batch_run_is_bundled_by_replay_without_changing_its_row(tmp_path):
    spec = BatchSpec(
        name="bundle",
        planners=["apf_fb"],
        scenario={"backend": "sumo", "traffic_vph": 600.0},
        traces="none",
    )
    results = tmp_path / "results"
    assert run_batch(spec, results, workers=1).done == 1
    (row,) = read_rows(results)
    out = tmp_path / "b"
    rc = cli_main(["replay", str(results), row["run_id"], "--bundle", str(out)])
    assert rc == 0  # the rerun with the FCD reproduces the stored row
    assert (out / TRACE).is_file()
    proc = _play(out, tmp_path / "played.xml")
    assert proc.returncode == 0, proc.stderr
    assert {"ego", "cutter"} <= {vid for _, vid in _fcd(tmp_path / "played.xml")}


def test_run_bundle_writes_the_bundle_and_keeps_json_on_stdout(tmp_path, capsys):
    out = tmp_path / "run-bundle"
    assert cli_main(["run", "--bundle", str(out), "--json", "--ego-speed", "25"]) == 0
    captured = capsys.readouterr()
    row = json.loads(captured.out)  # the row alone
    assert row["ego_speed_mps"] == 25.0 and "replay.sumocfg" in captured.err
    info = json.loads((out / INFO).read_text())
    assert info["spec"]["scenario"]["ego_speed_mps"] == 25.0
    assert {"ego", "cutter"} <= set(info["vehicle_ids"])
    assert _play(out, tmp_path / "played.xml").returncode == 0


def test_bundles_refuse_what_they_cannot_replay(tmp_path, capsys):
    harness = RunSpec(run_id="h", planner="espp_apf", seed=0, scenario=ScenarioParams())
    with pytest.raises(ValueError, match="bundle: run 'h' ran on the 'harness' backend"):
        bundle_run(harness, tmp_path / "h")
    with pytest.raises(ValueError, match=r"before its takeover \(ValueError: ego_start_x_m"):
        bundle_run(SPEC, tmp_path / "early", ego_start_x_m=9000.0)  # an error row, no replay
    with pytest.raises(ValueError, match=r"replay_dir: .* not both"):
        SumoOptions(fcd_file=Path("f.xml"), replay_dir=tmp_path)
    assert cli_main(["run", "--bundle", str(tmp_path / "x"), "--fcd", "f.xml"]) == 2
    assert "--fcd" in capsys.readouterr().err
