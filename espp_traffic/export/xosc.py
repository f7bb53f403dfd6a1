"""An OpenSCENARIO 1.x scenario of a run, on an OpenDRIVE road, written with ``scenariogeneration``.

``export_xosc(trace, road, out_dir, name)`` writes ``NAME.xosc`` and the road
it names, ``NAME.xodr`` (referenced by its file name, beside it), so that an
OpenSCENARIO player (esmini, CARLA's ScenarioRunner) replays the run:

* **The road** is a straight OpenDRIVE road along ``+x``: the reference line
  is the left edge of the travel lanes (planner ``y = y_upper``), the travel
  lanes are the right lanes ``-1`` (leftmost) to ``-n`` (rightmost, planner
  lane 0) with the run's widths, lane ``-(n+1)`` is the shoulder (type
  ``shoulder``, the run's width); broken marks between travel lanes, solid at
  their two outer edges. Its length is the run's road (``x_start_m`` to
  ``x_end_m``).
* **The world frame is the planner frame** (``docs/results-schema.md``): a
  position in the scenario is the trace's ``(x_m, y_m)`` and ``heading_rad``;
  each vehicle's bounding box is centred on its reference point, so that
  point is the body's geometric centre, as in the trace.
* **Time**: scenario time 0 is the trace's first row (the takeover); a trace
  row at ``t_s`` is at scenario time ``t_s - t_first``.
* **Every vehicle of the trace** (ego, cutter and the traffic the ego saw) is
  an entity, teleported in ``Init`` to its pose at time 0 with its speed, and
  follows its recorded poses as a ``FollowTrajectoryAction`` (a polyline with
  vertex times, absolute timing, following mode ``position``) from time 0.
  Vertices are the recorded poses every ``vertex_step_s`` (and the last one).
  The trace holds only what the ego saw: a traffic vehicle that entered the
  ego's sensor range after time 0 gets a first vertex at time 0 extrapolated
  back at its first recorded velocity, one that left it before the end a last
  vertex at the end extrapolated forward at its last velocity.
* The storyboard stops at the trace's end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espp_traffic.road import Road
from espp_traffic.world import EGO_ID

if TYPE_CHECKING:
    import pandas as pd

    from espp_traffic.batch.replay import Replay
    from espp_traffic.schema import RunSpec

VEHICLE_HEIGHT_M = 1.5
_T_EPS_S = 1e-6


@dataclass(frozen=True, slots=True)
class Vertex:
    """One polyline vertex: scenario time and pose (planner frame, geometric centre)."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float
    recorded: bool  # False: extrapolated beyond what the ego saw


@dataclass(frozen=True, slots=True)
class XoscExport:
    """What :func:`export_xosc` wrote: the two files and each entity's vertices."""

    xosc: Path
    xodr: Path
    time_offset_s: float  # trace t_s = scenario time + time_offset_s
    trajectories: dict[str, tuple[Vertex, ...]]


def _vertices(
    rows: pd.DataFrame, t0: float, t_end: float, step_s: float
) -> tuple[tuple[Vertex, ...], float]:
    """A vehicle's polyline (see the module docstring) and its speed at time 0."""
    rows = rows.sort_values("t_s")
    t = rows["t_s"].to_numpy() - t0
    x, y = rows["x_m"].to_numpy(), rows["y_m"].to_numpy()
    h, v = rows["heading_rad"].to_numpy(), rows["speed_mps"].to_numpy()
    keep: list[int] = []
    next_t = -math.inf
    for i, ti in enumerate(t):
        if ti >= next_t - _T_EPS_S:
            keep.append(i)
            next_t = ti + step_s
    if keep[-1] != len(t) - 1:
        keep.append(len(t) - 1)
    out = [Vertex(float(t[i]), float(x[i]), float(y[i]), float(h[i]), True) for i in keep]
    first, last = out[0], out[-1]
    if first.t_s > _T_EPS_S:  # entered the sensor range later: extrapolate back to 0
        dt = first.t_s
        vx, vy = v[0] * math.cos(h[0]), v[0] * math.sin(h[0])
        out.insert(
            0, Vertex(0.0, first.x_m - vx * dt, first.y_m - vy * dt, first.heading_rad, False)
        )
    if last.t_s < t_end - _T_EPS_S:  # left it before the end: extrapolate on to the end
        dt = t_end - last.t_s
        vx, vy = v[-1] * math.cos(h[-1]), v[-1] * math.sin(h[-1])
        out.append(Vertex(t_end, last.x_m + vx * dt, last.y_m + vy * dt, last.heading_rad, False))
    speed0 = float(v[0])
    return tuple(out), speed0


def _opendrive(road: Road, name: str) -> Any:
    """The run's road as a ``scenariogeneration.xodr.OpenDrive`` (module docstring)."""
    from scenariogeneration import xodr

    planview = xodr.PlanView(road.x_start_m, road.y_upper_m, 0.0)
    planview.add_geometry(xodr.Line(road.x_end_m - road.x_start_m))
    centre = xodr.Lane()
    centre.add_roadmark(xodr.RoadMark(xodr.RoadMarkType.solid, 0.15))
    section = xodr.LaneSection(0, centre)
    widths = list(reversed(road.lane_widths_m))  # lane -1 is the leftmost travel lane
    for i, w in enumerate(widths):
        lane = xodr.Lane(xodr.LaneType.driving, a=w)
        outer = i == len(widths) - 1
        mark = xodr.RoadMarkType.solid if outer else xodr.RoadMarkType.broken
        lane.add_roadmark(xodr.RoadMark(mark, 0.15))
        section.add_right_lane(lane)
    if road.shoulder_width_m > 0.0:
        shoulder = xodr.Lane(xodr.LaneType.shoulder, a=road.shoulder_width_m)
        shoulder.add_roadmark(xodr.RoadMark(xodr.RoadMarkType.none))
        section.add_right_lane(shoulder)
    lanes = xodr.Lanes()
    lanes.add_lanesection(section)
    odr = xodr.OpenDrive(name)
    odr.add_road(xodr.Road(0, planview, lanes, name="freeway"))
    odr.adjust_roads_and_lanes()
    return odr


def export_xosc(
    trace: pd.DataFrame,
    road: Road,
    out_dir: Path,
    name: str,
    *,
    vertex_step_s: float = 0.1,
) -> XoscExport:
    """Write ``out_dir/NAME.xosc`` and ``out_dir/NAME.xodr`` from a run's trace (module docstring).

    ``trace`` has the trace columns (``docs/results-schema.md``); ``road`` is the
    run's road. ``vertex_step_s`` (0.01 to 1 s) is the spacing of the vertices.
    """
    from scenariogeneration import xosc

    if not (isinstance(vertex_step_s, int | float) and 0.01 <= vertex_step_s <= 1.0):
        raise ValueError(f"vertex_step_s: {vertex_step_s!r} is outside [0.01, 1] s")
    if trace.empty:
        raise ValueError("trace: the run has no trace rows to export")
    if not name or any(c in name for c in '/\\:*?"<>|'):
        raise ValueError(f"name: {name!r} is not a file name")
    t0 = float(trace["t_s"].min())
    t_end = float(trace["t_s"].max()) - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    xodr_path = out_dir / f"{name}.xodr"
    xosc_path = out_dir / f"{name}.xosc"
    _opendrive(road, name).write_xml(str(xodr_path))

    entities = xosc.Entities()
    init = xosc.Init()
    act = xosc.Act(
        "replay",
        xosc.ValueTrigger(
            "replay_start",
            0,
            xosc.ConditionEdge.none,
            xosc.SimulationTimeCondition(0, xosc.Rule.greaterThan),
        ),
    )
    step = xosc.TransitionDynamics(xosc.DynamicsShapes.step, xosc.DynamicsDimension.time, 0)
    trajectories: dict[str, tuple[Vertex, ...]] = {}
    ids = sorted(trace["vehicle_id"].unique(), key=lambda i: (i != EGO_ID, i))
    for vid in ids:
        rows = trace[trace["vehicle_id"] == vid]
        length, width = float(rows["length_m"].iloc[0]), float(rows["width_m"].iloc[0])
        box = xosc.BoundingBox(width, length, VEHICLE_HEIGHT_M, 0, 0, 0.5 * VEHICLE_HEIGHT_M)
        axle = 0.3 * length
        front = xosc.Axle(0.6, 0.65, 0.85 * width, axle, 0.325)
        rear = xosc.Axle(0.0, 0.65, 0.85 * width, -axle, 0.325)
        vehicle = xosc.Vehicle(vid, xosc.VehicleCategory.car, box, front, rear, 70.0, 12.0, 15.0)
        entities.add_scenario_object(vid, vehicle)
        vertices, speed0 = _vertices(rows, t0, t_end, vertex_step_s)
        trajectories[vid] = vertices
        p0 = vertices[0]
        init.add_init_action(
            vid, xosc.TeleportAction(xosc.WorldPosition(p0.x_m, p0.y_m, 0, p0.heading_rad))
        )
        init.add_init_action(vid, xosc.AbsoluteSpeedAction(speed0, step))
        polyline = xosc.Polyline(
            [p.t_s for p in vertices],
            [xosc.WorldPosition(p.x_m, p.y_m, 0, p.heading_rad) for p in vertices],
        )
        trajectory = xosc.Trajectory(f"{vid}_recorded", False)
        trajectory.add_shape(polyline)
        follow = xosc.FollowTrajectoryAction(
            trajectory,
            xosc.FollowingMode.position,
            xosc.ReferenceContext.absolute,
            1,
            0,
        )
        event = xosc.Event(f"{vid}_follow", xosc.Priority.override)
        event.add_action(f"{vid}_follow_recorded", follow)
        event.add_trigger(
            xosc.ValueTrigger(
                f"{vid}_start",
                0,
                xosc.ConditionEdge.none,
                xosc.SimulationTimeCondition(0, xosc.Rule.greaterOrEqual),
            )
        )
        maneuver = xosc.Maneuver(f"{vid}_maneuver")
        maneuver.add_event(event)
        group = xosc.ManeuverGroup(f"{vid}_group")
        group.add_actor(vid)
        group.add_maneuver(maneuver)
        act.add_maneuver_group(group)

    story = xosc.Story("recorded_run")
    story.add_act(act)
    stop = xosc.ValueTrigger(
        "replay_end",
        0,
        xosc.ConditionEdge.rising,
        xosc.SimulationTimeCondition(t_end, xosc.Rule.greaterThan),
        "stop",
    )
    storyboard = xosc.StoryBoard(init, stop)
    storyboard.add_story(story)
    scenario = xosc.Scenario(
        name,
        "espp-traffic",
        xosc.ParameterDeclarations(),
        entities,
        storyboard,
        xosc.RoadNetwork(roadfile=xodr_path.name),
        xosc.Catalog(),
        osc_minor_version=2,
    )
    scenario.write_xml(str(xosc_path))
    return XoscExport(xosc_path, xodr_path, t0, trajectories)


def road_of_run(spec: RunSpec) -> Road:
    """The road a run drives on (its world's, without starting it)."""
    from espp_traffic.runner import make_world

    world = make_world(spec)
    try:
        return world.road
    finally:
        world.close()


def export_stored_run(
    results_dir: str | Path, run_id: str, out_dir: Path, *, vertex_step_s: float = 0.1
) -> tuple[XoscExport, Replay | None]:
    """Export ``run_id`` of a results folder as ``out_dir/RUN_ID.xosc`` (and ``.xodr``).

    The trace is the folder's ``traces/RUN_ID.csv`` when the batch kept it;
    otherwise the run is replayed for it (and compared with its stored row, as
    by ``espp-traffic replay``: the :class:`Replay` is returned, else None).
    """
    import tempfile

    import pandas as pd

    from espp_traffic.batch.replay import ResultsFolder
    from espp_traffic.batch.sink import TRACES_DIR

    folder = ResultsFolder.open(results_dir)
    if run_id not in folder.runs:
        raise ValueError(f"run_id: {run_id!r} is not a run of the batch in {folder.path}")
    spec = folder.runs[run_id][1]
    stored = folder.path / TRACES_DIR / f"{run_id}.csv"
    replay = None
    if stored.is_file():
        trace = pd.read_csv(stored)
    else:
        with tempfile.TemporaryDirectory(prefix="espp-xosc-") as tmp:
            replay = folder.replay(run_id, Path(tmp) / "trace.csv")
            if replay.trace_path is None:
                raise ValueError(f"run_id: {run_id!r} failed on replay; it has no trace to export")
            trace = pd.read_csv(replay.trace_path)
    exported = export_xosc(trace, road_of_run(spec), out_dir, run_id, vertex_step_s=vertex_step_s)
    return exported, replay
