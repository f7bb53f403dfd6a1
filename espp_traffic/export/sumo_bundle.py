"""A SUMO replay bundle of one run: network, vTypes, FCD and ``replay.sumocfg``.

``sumo -c OUT/replay.sumocfg`` (or ``sumo-gui -c ...``) plays the run back with
SUMO's FCD-replay device (``--device.fcd-replay.files``, SUMO 1.20 and later):
every vehicle of the FCD is inserted at its first recorded step and moved to
its recorded pose at every step (``moveToXY``, lane permissions ignored, so the
ego may enter the shoulder). What the run left in its ``replay_dir``
(:attr:`espp_traffic.sim.options.SumoOptions.replay_dir`) becomes:

``network.net.xml``
    a copy of the run's network;
``vtypes.add.xml``
    the vTypes the FCD names (``ego_type``, ``cutter_type``, ``traffic_type``);
``fcd.xml``
    the run's FCD from the ego's insertion on (the traffic warm-up before it is
    left out: vehicles removed to make room for ego and cutter would otherwise
    be inserted by the replay and, their record ending, drive on under SUMO's
    control);
``replay.sumocfg``
    begin at the insertion, end one step after the last recorded step, the
    run's step length and lateral resolution; insertion checks off (a replayed
    vehicle enters at its recorded step, whatever its gaps: the device follows
    a trajectory entry by entry, so a delayed insertion would delay the whole
    trajectory); collisions only warned of, no teleports;
``gui-settings.xml``
    for ``sumo-gui``: a real-time delay and the view on the ego's insertion;
``trace.csv``
    the run's trace (planner frame, ``docs/results-schema.md``);
``bundle.json``
    the run's spec, the frame offsets and the time offset between the trace
    and the FCD (``fcd time = trace t_s + time_offset_s``).
"""

from __future__ import annotations

import csv
import json
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espp_traffic.sim.options import REPLAY_FCD, REPLAY_INFO, REPLAY_VTYPES
from espp_traffic.world import EGO_ID

if TYPE_CHECKING:
    from espp_traffic.batch.replay import Replay
    from espp_traffic.runner import RunOutput
    from espp_traffic.schema import RunSpec

CONFIG = "replay.sumocfg"
NETWORK = "network.net.xml"
VTYPES = "vtypes.add.xml"
FCD = "fcd.xml"
GUI_SETTINGS = "gui-settings.xml"
TRACE = "trace.csv"
INFO = "bundle.json"
_T_EPS_S = 1e-6


@dataclass(frozen=True, slots=True)
class ReplayBundle:
    """A written bundle: its folder, the replay's time window and what it replays.

    ``time_offset_s`` is the FCD's time minus the trace's ``t_s`` (None without
    a trace); ``vehicle_ids`` every vehicle of the bundle's FCD.
    """

    directory: Path
    begin_s: float
    end_s: float
    step_length_s: float
    vehicle_ids: tuple[str, ...]
    time_offset_s: float | None

    @property
    def config(self) -> Path:
        return self.directory / CONFIG


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _trim_fcd(source: Path, target: Path, begin_s: float) -> tuple[float, list[str]]:
    """Copy the FCD's time steps from ``begin_s`` on; the last step's time and the ids."""
    last = begin_s
    ids: dict[str, None] = {}
    with target.open("w", encoding="utf-8") as out:
        out.write('<?xml version="1.0" encoding="UTF-8"?>\n<fcd-export>\n')
        for _, elem in ET.iterparse(source, events=("end",)):
            if elem.tag != "timestep":
                continue
            t = float(elem.get("time", "nan"))
            if t >= begin_s - _T_EPS_S:
                last = t
                for v in elem.iter("vehicle"):
                    ids.setdefault(v.get("id", ""), None)
                elem.tail = "\n"
                out.write("    " + ET.tostring(elem, encoding="unicode"))
            elem.clear()
        out.write("</fcd-export>\n")
    return last, list(ids)


def _config_xml(begin_s: float, end_s: float, step_s: float, lat_res_m: float | None) -> str:
    processing = [
        '        <collision.action value="warn"/>',
        '        <collision.mingap-factor value="0"/>',
        '        <time-to-teleport value="-1"/>',
        '        <insertion-checks value="none"/>',
    ]
    if lat_res_m is not None:
        processing.insert(0, f'        <lateral-resolution value="{_fmt(lat_res_m)}"/>')
    return "\n".join(
        [
            "<configuration>",
            "    <input>",
            f'        <net-file value="{NETWORK}"/>',
            f'        <additional-files value="{VTYPES}"/>',
            "    </input>",
            "    <time>",
            f'        <begin value="{begin_s:.6f}"/>',
            f'        <end value="{end_s:.6f}"/>',
            f'        <step-length value="{_fmt(step_s)}"/>',
            "    </time>",
            "    <processing>",
            *processing,
            "    </processing>",
            "    <fcd_replay_device>",
            f'        <device.fcd-replay.files value="{FCD}"/>',
            "    </fcd_replay_device>",
            "    <report>",
            '        <no-step-log value="true"/>',
            '        <no-warnings value="true"/>',
            '        <duration-log.disable value="true"/>',
            "    </report>",
            "    <gui_only>",
            f'        <gui-settings-file value="{GUI_SETTINGS}"/>',
            "    </gui_only>",
            "</configuration>",
            "",
        ]
    )


def _gui_settings_xml(x_m: float, y_m: float, step_s: float) -> str:
    delay_ms = round(1000.0 * step_s)  # about real time
    return (
        "<viewsettings>\n"
        f'    <delay value="{delay_ms}"/>\n'
        f'    <viewport zoom="400" x="{x_m:.2f}" y="{y_m:.2f}"/>\n'
        "</viewsettings>\n"
    )


def _first_pose(fcd: Path, vehicle_id: str) -> tuple[float, float] | None:
    for _, elem in ET.iterparse(fcd, events=("end",)):
        if elem.tag == "vehicle" and elem.get("id") == vehicle_id:
            return float(elem.get("x", "0")), float(elem.get("y", "0"))
    return None


def write_bundle(
    replay_dir: Path,
    out_dir: Path,
    spec: RunSpec,
    trace_start_s: float | None = None,
    *,
    run_error: str | None = None,
) -> ReplayBundle:
    """Make the replay bundle of a run that wrote ``replay_dir`` (see the module docstring).

    ``trace_start_s`` is the ``t_s`` of the run's first trace row (the
    takeover, counted from the cut-in's start); it fixes the time offset
    between trace and FCD (None: unknown, no trace). A run that ended before
    its takeover left no ``replay.json``: a ``ValueError`` (with ``run_error``,
    the run's own error, when it failed).
    """
    info_path = replay_dir / REPLAY_INFO
    fcd_path = replay_dir / REPLAY_FCD
    if not info_path.is_file() or not fcd_path.is_file():
        why = f" ({run_error})" if run_error else ""
        raise ValueError(
            f"bundle: run {spec.run_id!r} ended before its takeover{why}; "
            "there is nothing to replay"
        )
    info: dict[str, Any] = json.loads(info_path.read_text(encoding="utf-8"))
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(info["network_file"], out_dir / NETWORK)
    shutil.copyfile(replay_dir / REPLAY_VTYPES, out_dir / VTYPES)
    begin = float(info["insert_fcd_time_s"])
    step = float(info["step_length_s"])
    last, ids = _trim_fcd(fcd_path, out_dir / FCD, begin)
    end = last + step
    (out_dir / CONFIG).write_text(
        _config_xml(begin, end, step, info["lateral_resolution_m"]), encoding="utf-8"
    )
    pose = _first_pose(out_dir / FCD, EGO_ID) or (0.0, 0.0)
    (out_dir / GUI_SETTINGS).write_text(_gui_settings_xml(*pose, step), encoding="utf-8")
    offset = None
    if trace_start_s is not None:
        offset = float(info["takeover_fcd_time_s"]) - trace_start_s
    meta = {
        "run_id": spec.run_id,
        "spec": spec.model_dump(mode="json"),
        "begin_s": begin,
        "end_s": end,
        "step_length_s": step,
        "takeover_fcd_time_s": info["takeover_fcd_time_s"],
        "time_offset_s": offset,
        "frame_x_offset_m": info["frame_x_offset_m"],
        "frame_y_offset_m": info["frame_y_offset_m"],
        "vehicle_ids": ids,
    }
    (out_dir / INFO).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return ReplayBundle(out_dir, begin, end, step, tuple(ids), offset)


def _need_sumo(spec: RunSpec) -> None:
    if spec.scenario.backend != "sumo":
        raise ValueError(
            f"bundle: run {spec.run_id!r} ran on the {spec.scenario.backend!r} backend; "
            "a SUMO replay bundle needs a run on the 'sumo' backend"
        )


def bundle_run(
    spec: RunSpec, out_dir: Path, **world_options: Any
) -> tuple[RunOutput, ReplayBundle]:
    """Run ``spec`` (with its trace) and write its replay bundle to ``out_dir``.

    ``world_options`` go to the SUMO world like ``run_one``'s (``replay_dir``
    is set here).
    """
    from espp_traffic.batch.sink import write_trace
    from espp_traffic.runner import run_one

    _need_sumo(spec)
    with tempfile.TemporaryDirectory(prefix="espp-bundle-") as tmp:
        out = run_one(spec, trace=True, replay_dir=Path(tmp), **world_options)
        start = None
        if out.trace is not None and len(out.trace):
            write_trace(out_dir, spec.run_id, out.trace, path=out_dir / TRACE)
            start = float(out.trace["t_s"].iloc[0])
        bundle = write_bundle(Path(tmp), out_dir, spec, start, run_error=out.result.error)
    return out, bundle


def bundle_stored_run(
    results_dir: str | Path, run_id: str, out_dir: Path
) -> tuple[Replay, ReplayBundle]:
    """Replay ``run_id`` of a results folder and write its bundle from that rerun.

    The rerun is compared with the stored row as by ``espp-traffic replay``
    (:meth:`espp_traffic.batch.replay.ResultsFolder.replay`); writing the
    FCD does not change a SUMO run, so a match is expected. The bundle is
    written whatever the comparison says; the caller reports it.
    """
    from espp_traffic.batch.replay import ResultsFolder
    from espp_traffic.runner import run_one

    folder = ResultsFolder.open(results_dir)
    if run_id not in folder.runs:
        raise ValueError(f"run_id: {run_id!r} is not a run of the batch in {folder.path}")
    _need_sumo(folder.runs[run_id][1])
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="espp-bundle-") as tmp:
        run_fn = partial(run_one, replay_dir=Path(tmp))
        result = folder.replay(run_id, out_dir / TRACE, run_fn=run_fn)
        start = _trace_start_s(result.trace_path)
        error = result.new.get("error") or None
        bundle = write_bundle(Path(tmp), out_dir, result.spec, start, run_error=error)
    return result, bundle


def _trace_start_s(path: Path | None) -> float | None:
    """The ``t_s`` of a trace file's first row (None without a file or rows)."""
    if path is None:
        return None
    with path.open(encoding="utf-8", newline="") as f:
        row = next(csv.DictReader(f), None)
    return None if row is None else float(row["t_s"])
