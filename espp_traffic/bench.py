"""A planner's compute cost in one process: its step, the closed loop in SUMO, SUMO alone.

What ``espp-traffic bench`` prints and ``benchmarks/bench_loop.py`` records. Three
measurements, taken one after the other in the same process, so the machine's load
touches all of them alike and their ratio is worth more than any one figure:

1. **Planner step** (:func:`planner_step`). The planner drives the paper's scene
   (:class:`~espp_traffic.harness.SceneWorld`, ego 30 m/s, cutter +2 m/s one body
   length ahead) to its end ``repeats`` times; the loop's own timing of every
   ``Planner.step`` (APF, trigger, ESPP path, MPC) gives the median and the 99th
   percentile.
2. **Per obstacle** (:func:`per_obstacle_cost`). The same scene with ``n`` more
   vehicles in the sensor range: in the lane left of the ego, behind it at its own
   speed, 12 m apart, so they are in range for the whole run but never touch it.
   ``per_obstacle_us`` is the least-squares slope of the median step time over ``n``.
3. **Closed loop and SUMO alone** (:func:`closed_loop`, :func:`sumo_only`). For each
   seed the run of :func:`espp_traffic.runner.run_one` in SUMO (network, traffic, SUMO
   step of the scenario) with its world started outside the clock: the real-time
   factor is simulated seconds from the takeover to the run's end per wall second
   of the loop. The baseline is the same network, traffic, seed and step with SUMO
   driving every vehicle (the ego too) for the same simulated time
   (:meth:`~espp_traffic.sim.world.SumoWorld.coast`). Per run also the loop's wall and
   CPU time (this process's, ``time.process_time``) per control step: on a shared
   machine the CPU time moves less with the load than the wall time does.

The first closed-loop run (seed ``seeds``, not reported) warms the imports, the
compiled kernels and the solver's first-call costs. Nothing here is asserted against
a wall-clock limit; :class:`BenchReport` carries the load average at the start and the
end beside the figures.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from dataclasses import asdict, dataclass, field
from importlib import metadata
from typing import Any

from espp_traffic.loop import LoopStep, run_closed_loop
from espp_traffic.planning import CONTROL_PERIOD_S
from espp_traffic.runner import build_planner, build_plant, make_world
from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.vehicle.params import vehicle_params
from espp_traffic.world import World

#: extra vehicles in range for the per-obstacle slope
OBSTACLE_COUNTS = (0, 2, 4, 8)
#: spacing of the extra vehicles behind the ego (m), first one this far behind its CG
EXTRA_SPACING_M = 12.0
#: the packages whose versions a report names
VERSION_PACKAGES = ("espp-traffic", "numpy", "scipy", "osqp", "numba", "eclipse-sumo")


@dataclass(frozen=True, slots=True)
class BenchReport:
    """One ``bench`` result: the figures, what was measured, and where (``to_dict``)."""

    planner: str
    network: str
    traffic_vph: float
    seeds: int
    planner_step_p50_ms: float
    planner_step_p99_ms: float
    planner_steps: int
    per_obstacle_us: float
    per_obstacle_median_us: dict[int, float]
    closed_loop_rtf: float | None
    sumo_only_rtf: float | None
    ratio_sumo_only_to_closed_loop: float | None
    closed_loop_us_per_step: float | None
    closed_loop_cpu_us_per_step: float | None
    closed_loop_runs: list[dict[str, Any]]
    sumo_only_runs: list[dict[str, Any]]
    load_average: dict[str, list[float]]
    cpu_count: int | None
    python: str
    versions: dict[str, str | None]
    machine: str = field(default_factory=platform.machine)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["per_obstacle_median_us"] = {str(k): v for k, v in self.per_obstacle_median_us.items()}
        return out


class _StepTimes:
    """An observer keeping the loop's own timing of every planner step (ms); no columns."""

    def __init__(self) -> None:
        self.ms: list[float] = []

    def update(self, step: LoopStep) -> None:
        if step.action is not None:
            self.ms.append(step.action.compute_ms)

    def fields(self) -> dict[str, Any]:
        return {}


class _WithFollowers:
    """A world with ``n`` more vehicles in range: left lane, behind the ego, at its speed."""

    def __init__(self, inner: World, n: int, lane_y_m: float) -> None:
        self.inner = inner
        self.n = n
        self.lane_y_m = lane_y_m
        self.road = inner.road
        self._ego: EgoState | None = None

    def start(self) -> EgoState:
        self._ego = self.inner.start()
        return self._ego

    def obstacles(self, t_s: float) -> list[ObstacleState]:
        out = self.inner.obstacles(t_s)
        ego = self._ego
        if ego is None or not self.n:
            return out
        extra = [
            ObstacleState(
                f"follower{i}",
                ego.x_m - EXTRA_SPACING_M * (i + 1),
                self.lane_y_m,
                0.0,
                ego.vx_mps,
                0.0,
                4.5,
                1.8,
            )
            for i in range(self.n)
        ]
        return out + extra

    def advance(self, t_s: float, ego: EgoState) -> None:
        self._ego = ego
        self.inner.advance(t_s, ego)

    def cutin(self) -> Any:
        return self.inner.cutin()

    def external_collisions(self) -> Any:
        return self.inner.external_collisions()

    def close(self) -> None:
        self.inner.close()


def _quantile(values: list[float], q: float) -> float:
    """The ``q`` quantile (linear interpolation, numpy's default)."""
    s = sorted(values)
    if not s:
        raise ValueError("no samples")
    pos = q * (len(s) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def scene_spec(planner: str) -> RunSpec:
    """The paper's scene at 30 m/s (harness backend) for ``planner``."""
    return RunSpec(
        run_id=f"bench-{planner}", planner=planner, scenario=ScenarioParams(ego_speed_mps=30.0)
    )


def _scene_step_ms(planner: str, n_extra: int) -> list[float]:
    spec = scene_spec(planner)
    inner = make_world(spec)
    world = _WithFollowers(inner, n_extra, inner.road.lane_centres_m[1])
    try:
        ego0 = world.start()
        params = vehicle_params(spec.scenario.vehicle)
        times = _StepTimes()
        run_closed_loop(
            world,
            build_planner(spec, world),
            build_plant(spec, ego0),
            spec,
            params,
            observers=(times,),
        )
    finally:
        world.close()
    return times.ms


def planner_step(planner: str, repeats: int = 3) -> dict[str, float]:
    """Median and p99 (ms) of the planner's step over ``repeats`` runs of the paper scene."""
    if repeats < 1:
        raise ValueError(f"repeats: {repeats} must be at least 1")
    ms: list[float] = []
    for _ in range(repeats):
        ms += _scene_step_ms(planner, 0)
    return {"p50_ms": _quantile(ms, 0.5), "p99_ms": _quantile(ms, 0.99), "steps": len(ms)}


def per_obstacle_cost(
    planner: str, counts: tuple[int, ...] = OBSTACLE_COUNTS
) -> tuple[float, dict[int, float]]:
    """``(slope us per obstacle, {n: median step us})`` over the extra-vehicle counts."""
    if len(set(counts)) < 2:
        raise ValueError(f"counts: {counts} needs at least two different counts")
    medians = {n: 1e3 * statistics.median(_scene_step_ms(planner, n)) for n in counts}
    xs = list(medians)
    ys = [medians[n] for n in xs]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum(
        (x - mx) ** 2 for x in xs
    )
    return slope, medians


def sumo_spec(planner: str, network: str, traffic_vph: float, seed: int) -> RunSpec:
    """A SUMO run of the paper's cut-in (scripted) on ``network`` with ``traffic_vph``."""
    return RunSpec(
        run_id=f"bench-{planner}-{seed}",
        planner=planner,
        seed=seed,
        scenario=ScenarioParams(
            backend="sumo", network=network, cutin="scripted", traffic_vph=traffic_vph
        ),
    )


def closed_loop(spec: RunSpec) -> dict[str, Any]:
    """One closed-loop run in SUMO: simulated s, wall s of the loop and of the start, RTF."""
    world = make_world(spec)
    try:
        t0 = time.perf_counter()
        ego0 = world.start()
        t1, c1 = time.perf_counter(), time.process_time()
        params = vehicle_params(spec.scenario.vehicle)
        outcome = run_closed_loop(
            world, build_planner(spec, world), build_plant(spec, ego0), spec, params
        )
        t2, c2 = time.perf_counter(), time.process_time()
    finally:
        world.close()
    sim_s = outcome.fields.get("sim_time_s")
    loop_s = t2 - t1
    steps = round(sim_s / CONTROL_PERIOD_S) if sim_s else 0
    return {
        "seed": spec.seed,
        "end_reason": outcome.fields.get("end_reason"),
        "sim_s": sim_s,
        "start_wall_s": t1 - t0,
        "loop_wall_s": loop_s,
        "loop_cpu_s": c2 - c1,
        "control_steps": steps,
        "us_per_step": 1e6 * loop_s / steps if steps else None,
        "cpu_us_per_step": 1e6 * (c2 - c1) / steps if steps else None,
        "rtf": sim_s / loop_s if sim_s else None,
    }


def sumo_only(spec: RunSpec, sim_s: float) -> dict[str, Any]:
    """SUMO alone on ``spec``'s network, traffic, seed and step for ``sim_s`` after the takeover."""
    from espp_traffic.sim.world import SumoWorld

    world = SumoWorld(spec)
    try:
        t0 = time.perf_counter()
        world.start()
        t1 = time.perf_counter()
        world.coast(sim_s)
        t2 = time.perf_counter()
    finally:
        world.close()
    return {
        "seed": spec.seed,
        "sim_s": sim_s,
        "start_wall_s": t1 - t0,
        "loop_wall_s": t2 - t1,
        "rtf": sim_s / (t2 - t1),
    }


def versions() -> dict[str, str | None]:
    """The installed versions of :data:`VERSION_PACKAGES` (None: not installed)."""
    out: dict[str, str | None] = {}
    for name in VERSION_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # not available on this platform
        return []


def run_bench(
    planner: str = "espp_apf",
    network: str = "paper",
    traffic_vph: float = 1500.0,
    seeds: int = 3,
    *,
    repeats: int = 3,
) -> BenchReport:
    """Every measurement of the module docstring for ``planner``; a :class:`BenchReport`.

    Raises
    ------
    ValueError
        For an unknown planner or network, ``seeds`` or ``repeats`` below 1, or a
        traffic the scenario refuses (each names the field).
    """
    from espp_traffic.planning import planner_names
    from espp_traffic.sim.network import NETWORK_NAMES

    if planner not in planner_names():
        raise ValueError(f"planner: {planner!r} is not one of {', '.join(planner_names())}")
    if network not in NETWORK_NAMES:
        raise ValueError(f"network: {network!r} is not one of {', '.join(NETWORK_NAMES)}")
    if seeds < 1:
        raise ValueError(f"seeds: {seeds} must be at least 1")
    if repeats < 1:
        raise ValueError(f"repeats: {repeats} must be at least 1")
    load_start = _load()
    specs = [sumo_spec(planner, network, traffic_vph, seed) for seed in range(seeds)]
    closed_loop(sumo_spec(planner, network, traffic_vph, seeds))  # warm-up, not reported
    step = planner_step(planner, repeats)
    slope, medians = per_obstacle_cost(planner)
    loops = [closed_loop(s) for s in specs]
    floors = [
        sumo_only(s, run["sim_s"]) for s, run in zip(specs, loops, strict=True) if run["sim_s"]
    ]
    loop_rtf = [r["rtf"] for r in loops if r["rtf"]]
    floor_rtf = [r["rtf"] for r in floors]
    cl = statistics.median(loop_rtf) if loop_rtf else None
    so = statistics.median(floor_rtf) if floor_rtf else None
    per_step = [r["us_per_step"] for r in loops if r["us_per_step"]]
    cpu_step = [r["cpu_us_per_step"] for r in loops if r["cpu_us_per_step"]]
    return BenchReport(
        planner=planner,
        network=network,
        traffic_vph=traffic_vph,
        seeds=seeds,
        planner_step_p50_ms=step["p50_ms"],
        planner_step_p99_ms=step["p99_ms"],
        planner_steps=int(step["steps"]),
        per_obstacle_us=slope,
        per_obstacle_median_us=medians,
        closed_loop_rtf=cl,
        sumo_only_rtf=so,
        ratio_sumo_only_to_closed_loop=so / cl if cl and so else None,
        closed_loop_us_per_step=statistics.median(per_step) if per_step else None,
        closed_loop_cpu_us_per_step=statistics.median(cpu_step) if cpu_step else None,
        closed_loop_runs=loops,
        sumo_only_runs=floors,
        load_average={"start": load_start, "end": _load()},
        cpu_count=os.cpu_count(),
        python=platform.python_version(),
        versions=versions(),
    )
