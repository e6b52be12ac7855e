"""Multi-station coverage (``ff3d cover``): the fewest stations that reach the whole target,
each planned with the coverage planner on its share, and the union coat.

:func:`cover` runs the reach study (:func:`ff3d.stations.place.place`), keeps for each
base the target points it reaches with the stream planned along their normals (what the
planner will ask for), chooses the stations by a set cover (:mod:`ff3d.stations.setcover`),
shares the target's raster out among them with blended seams (:mod:`ff3d.stations.split`),
plans every station with the coverage planner and checks it exactly
(:func:`ff3d.pipeline.plan.plan`'s parts), lays every station's film on one thickness map
over the whole target (the union coat: the statistics as a plan's, over the whole
target and per station) and costs the job (:mod:`ff3d.stations.job`). The file
``ff3d-cover/1`` is :func:`ff3d.export.cover_file.cover_to_dict`'s.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ff3d.coverage.coat import Coat
from ff3d.coverage.deposit import Samples, deposit, samples
from ff3d.coverage.patches import Region
from ff3d.coverage.rasters import CoverageLayout
from ff3d.coverage.surface import RefinedSurface, refined_surface
from ff3d.errors import PlanError
from ff3d.geometry.transforms import FloatArray
from ff3d.planning.trajectory import PreparedPlan, Trajectory
from ff3d.scene import Scene
from ff3d.scene.robot_setup import setup_robot
from ff3d.stations.assemble import plan_station
from ff3d.stations.place import PlaceResult, place
from ff3d.stations.reach import REACHED
from ff3d.stations.setcover import SetCover, solve_set_cover
from ff3d.stations.split import Share, share_out, station_path
from ff3d.stations.study import Progress, rolls_of
from ff3d.stations.targets import Targets, target_regions

#: The union coat's map is sampled this fraction of the spray width apart.
MAP_SPACING = 0.25
#: Statistics that mean nothing for one station's share of the union coat.
_JOB_ONLY = ("overspray_frac", "deposited_m3", "map_edge_m", "compute_time_s")


@dataclass(eq=False)
class StationPlan:
    """One station: where its base stands and the plan of its share.

    Attributes:
        index: its number in the job (0, 1, ...). candidate: the base's index in the study.
        T_world_base: ``(4, 4)``. trajectory: its plan, exactly checked
            (``trajectory.verification``). prepared: what it was planned from.
        targets: the target points its passes paint; area_m2: their area.
        coat: the union coat's statistics over its share.
    """

    index: int
    candidate: int
    T_world_base: FloatArray
    trajectory: Trajectory
    prepared: PreparedPlan
    targets: int
    area_m2: float
    coat: dict[str, Any]

    @property
    def collisions(self) -> int:
        v = self.trajectory.verification
        return 0 if v is None else len(v.collisions)


@dataclass(eq=False)
class CoverResult:
    """A job of several stations over the scene's coverage target.

    Attributes:
        scene: the job. placement: the reach study. set_cover: the stations' choice.
        stations: each station's plan, in the order chosen (``job["order"]`` visits them).
        share: who paints what. coat: the union coat (:class:`ff3d.coverage.coat.Coat`).
        map: the union coat's map ``{points (M, 3), normals (M, 3), thickness_um (M,),
            station (M,)}`` sampled over the target.
        unreached: regions of target points no base reaches; unpainted: regions no
            station's passes paint (reached, but not with the planned stream).
        job: the order, moves and times (:func:`ff3d.stations.job.job_summary`).
        compute_time_s: the whole call's wall time.
    """

    scene: Scene
    placement: PlaceResult
    set_cover: SetCover
    stations: list[StationPlan]
    share: Share
    coat: Coat
    map: dict[str, Any]
    unreached: list[dict[str, Any]]
    unpainted: list[dict[str, Any]]
    job: dict[str, Any]
    compute_time_s: float

    @property
    def station_count(self) -> int:
        return len(self.stations)

    @property
    def collisions(self) -> int:
        return sum(s.collisions for s in self.stations)


def planned_reach(placement: PlaceResult, min_score: float = 0.0) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:  # fmt: skip
    """``(C, N)`` which base reaches which target with the stream as planned and the tool
    at the roll that base paints that target's patch with, with a pose score of at least
    ``min_score``; and ``(C, K)`` those rolls (:func:`ff3d.stations.study.rolls_of`)."""
    study, t = placement.study, placement.targets
    roll = study.roll.astype(np.int64)
    reach = (study.code == REACHED) & (study.direction == roll[:, t.part])
    return np.asarray(reach & (study.score >= min_score)), roll


def _station_scene(scene: Scene, T_world_base: FloatArray) -> Scene:
    """The scene with its base at a station (its start: the IK solution at the path's
    first pose with the most margin to the limits)."""
    from ff3d.kinematics.arm import mid_range

    robot = setup_robot(scene.robot)
    setup = dataclasses.replace(
        scene.robot, T_world_base=np.asarray(T_world_base, dtype=np.float64),
        home=mid_range(robot), auto_home=True,
    )  # fmt: skip
    return scene.replace(robot=setup)


def _vertex_targets(targets: Targets, surface: RefinedSurface) -> NDArray[np.int64]:
    """``(V,)`` the target point nearest each vertex of the union map, on its patch."""
    union = targets.union
    part = union.part_of(surface.uv)
    out = np.full(len(surface.uv), -1, dtype=np.int64)
    for k in range(len(targets.parts)):
        m, idx = np.nonzero(part == k)[0], np.nonzero(targets.part == k)[0]
        if len(m) and len(idx):
            _, near = cKDTree(targets.pq[idx]).query(surface.uv[m] - union.offsets[k])
            out[m] = idx[near]
    return out


def _interior(targets: Targets, surface: RefinedSurface, vtarget: NDArray[np.int64], station: NDArray[np.int64], k: int, width: float) -> RefinedSurface:  # fmt: skip
    """The map weighted where station k's coat-speed least squares evens the film out
    (the stations are planned in turn, 0 first): its share and the shares of the
    stations planned before it (whose film it is given), less what lies within a spray
    width of a target a station planned after it paints on the same face (that
    station's to even out: a seam it has not laid yet; the next bay across a stiffener
    is no seam)."""
    st = np.where(vtarget >= 0, station[np.maximum(vtarget, 0)], -1)
    mine = (st >= 0) & (st <= k)
    vpart = targets.part[np.maximum(vtarget, 0)]
    for part in np.unique(vpart[mine]):
        v = mine & (vpart == part)
        others = targets.points[(station > k) & (targets.part == part)]
        if len(others):
            d, _ = cKDTree(others).query(surface.vertices[v], distance_upper_bound=width)
            idx = np.nonzero(v)[0]
            mine[idx[np.isfinite(d)]] = False
    w8 = surface.weight * mine
    return dataclasses.replace(surface, weight=w8, in_region=w8 > 0)


def _station_layout(layout: CoverageLayout, surface: RefinedSurface, mine: NDArray[np.bool_], W: float) -> CoverageLayout:  # fmt: skip
    """The whole target's layout with the map's weights kept on one station's share."""
    w = surface.weight * mine
    own = dataclasses.replace(surface, weight=w, in_region=w > 0)
    region = Region(polygons=layout.region.polygons, outline=layout.region.outline, area_m2=None,
                    faces=layout.region.faces)  # fmt: skip
    return dataclasses.replace(layout, region=region, cache={("refined", W): own})


def _plan_station(scene: Scene, k: int, cand: int, T: FloatArray, cp: Any, own: RefinedSurface, before: FloatArray) -> tuple[Trajectory, PreparedPlan]:  # fmt: skip
    traj, prep = plan_station(_station_scene(scene, T), cp, coat_surface=own, coat_background_m=before)  # fmt: skip
    traj.extra["station"] = k
    traj.extra["candidate"] = cand
    return traj, prep


def _no_samples() -> Samples:
    z = np.zeros((0, 3))
    return Samples(z, z, z, z, np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))


def _coat_of(scene: Scene, surface: RefinedSurface, parts: list[tuple[Trajectory, Samples]], dry: FloatArray, area: float, t0: float) -> Coat:  # fmt: skip
    spray = scene.spray
    spray_s = float(sum(s.spray_time_s for _, s in parts))
    return Coat(
        spray=spray, surface=surface, dry_m=dry,
        samples=parts[0][1] if parts else _no_samples(),
        stream_length_m=scene.stream.length_m, spray_time_s=spray_s,
        cycle_time_s=float(sum(t.time[-1] if t.n_steps else 0.0 for t, _ in parts)),
        sprayed_m3=spray.dry_rate_m3_s * spray_s, spacing_m=0.0, passes=0,
        region_area_m2=area, compute_time_s=time.perf_counter() - t0,
    )  # fmt: skip


def _union_map(targets: Targets, surface: RefinedSurface, dry: FloatArray, station: NDArray[np.int64], width: float) -> dict[str, Any]:  # fmt: skip
    """The union coat sampled over every patch about ``MAP_SPACING`` spray widths apart:
    each sample's film is its nearest map vertex's (on its patch)."""
    from ff3d.stations.targets import _grid

    union = targets.union
    vpart = union.part_of(surface.uv)
    P, N, T, S = [], [], [], []
    for k, (patch, region) in enumerate(zip(targets.parts.patches, targets.parts.regions)):
        centres, _, _ = _grid(region.polygons, MAP_SPACING * width)
        pq = centres[region.contains(centres)]
        vm = np.nonzero(vpart == k)[0]
        if len(pq) == 0 or len(vm) == 0:
            continue
        p3, n3, ok = patch.to3d(pq)
        _, near = cKDTree(surface.uv[vm] - union.offsets[k]).query(pq[ok])
        P.append(p3[ok])
        N.append(n3[ok])
        T.append(dry[vm[near]] * 1e6)
        idx = np.nonzero(targets.part == k)[0]
        _, tn = cKDTree(targets.pq[idx]).query(pq[ok])
        S.append(station[idx[tn]])
    cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)  # noqa: E731
    return {"points": cat(P, (0, 3)), "normals": cat(N, (0, 3)), "thickness_um": cat(T, (0,)),
            "station": cat(S, (0,)).astype(np.int64)}  # fmt: skip


#: One station's plan as the coat sees it: its trajectory, spray samples and layout.
_Run = tuple[Trajectory, Samples, CoverageLayout]


def _plan_stations(
    scene: Scene,
    placement: PlaceResult,
    share: Share,
    chosen: list[int],
    union: RefinedSurface,
    vtarget: NDArray[np.int64],
    say: Progress,
) -> tuple[list[StationPlan], list[_Run], FloatArray]:
    """Plan each chosen station over its share (:func:`cover`): the stations, each one's
    (trajectory, spray samples, layout) and the dry film all of them lay on ``union``."""
    st, targets = scene.stations, placement.targets
    assert st is not None
    W = scene.spray.width_m
    vstation = np.where(vtarget >= 0, share.target_station[np.maximum(vtarget, 0)], -1)
    stations, runs = [], []
    dry = np.zeros(len(union.vertices))
    for k, cand in enumerate(chosen):
        say(0.62 + 0.33 * k / len(chosen), f"planning station {k + 1} of {len(chosen)}")
        T = placement.candidates.poses[cand]
        layout = _station_layout(targets.layout, union, vstation == k, W)
        cp = station_path(
            targets, share, k, T[:3, 3], layout, step_m=_step(scene), tilt_max=st.angle_tol_rad
        )
        if cp is None:
            continue
        inner = _interior(targets, union, vtarget, share.target_station, k, W)
        traj, prep = _plan_station(scene, k, cand, T, cp, inner, dry.copy())
        tm = traj.extra.get("timing", {})
        say(0.62 + 0.33 * (k + 1) / len(chosen), f"station {k + 1} planned: {traj.n_steps} steps in {tm.get('total_s', 0.0):.0f} s ({tm.get('pieces_s', 0.0):.0f} s pieces, {tm.get('coat_speed_s', 0.0):.0f} s coat speed, {tm.get('verify_s', 0.0):.0f} s check)")  # fmt: skip
        s = samples(scene.spray, scene.stream.length_m, scene.planner.dt_s, traj.spot, traj.nozzle,
                    traj.R_stream, traj.R_planned, traj.spray_on, curved=True)  # fmt: skip
        film = deposit(union, scene.spray, scene.stream.length_m, s)
        dry += film
        runs.append((traj, s, layout))
        mine = share.target_station == k
        stations.append(StationPlan(k, int(cand), T, traj, prep, int(mine.sum()),
                                    float(targets.area[mine].sum()), {}))  # fmt: skip
    return stations, runs, dry


def _station_coats(
    scene: Scene,
    stations: list[StationPlan],
    runs: list[_Run],
    dry: FloatArray,
    t0: float,
) -> None:
    """Each station's own coat statistics over its share (``plan.coat``)."""
    W = scene.spray.width_m
    for plan, (traj, s, layout) in zip(stations, runs):
        own = layout.cache[("refined", W)]
        if own.weight.sum() > 0:
            c = _coat_of(scene, own, [(traj, s)], dry, float(own.weight.sum()), t0)
            plan.coat = {k: v for k, v in c.statistics.items() if k not in _JOB_ONLY}


def cover(
    scene: Scene,
    *,
    workers: int = 1,
    progress: Progress | None = None,
    placement: PlaceResult | None = None,
) -> CoverResult:
    """Cover the scene's coverage target from the fewest stations (module docstring).

    Args:
        scene: a scene with a coverage path and ``stations``.
        workers: processes for the reach study.
        progress: called with (fraction done, what).
        placement: the scene's reach study, if made already (:func:`place`).

    Raises:
        PlanError: no stations section or coverage path, or no base reaches anything.
    """
    t0 = time.perf_counter()
    say = progress or (lambda f, m: None)
    if placement is None:
        placement = place(scene, workers=workers, progress=lambda f, m: say(0.6 * f, m))
    st, targets = scene.stations, placement.targets
    assert st is not None
    reach, rolled = planned_reach(placement, st.min_score)
    if not reach.any():
        raise PlanError("no candidate base reaches any target point with the stream along its normal")  # fmt: skip
    sc = solve_set_cover(reach, placement.score, time_limit_s=st.time_limit_s)
    say(0.62, f"{sc.count} stations ({sc.method}; LP bound {sc.lp_bound:.2f})")
    chosen = list(sc.chosen)
    band = st.overlap_m if st.overlap_m is not None else 2.0 * scene.spray.width_m
    share = share_out(targets, reach[chosen], placement.study.score[chosen], rolled[chosen], band=band, n_rolls=rolls_of(scene))  # fmt: skip
    W = scene.spray.width_m
    union = refined_surface(targets.layout, scene.spray)
    vtarget = _vertex_targets(targets, union)
    stations, runs, dry = _plan_stations(scene, placement, share, chosen, union, vtarget, say)
    say(0.96, "the union coat")
    area = float(targets.layout.region.area_m2 or union.weight.sum())
    coat = _coat_of(scene, union, [(t, s) for t, s, _ in runs], dry, area, t0)
    _station_coats(scene, stations, runs, dry, t0)
    from ff3d.stations.job import job_summary

    job = job_summary(
        np.array([p.T_world_base[:3, 3] for p in stations]).reshape(-1, 3),
        [float(p.trajectory.time[-1]) if p.trajectory.n_steps else 0.0 for p in stations],
        [scene.spray.flow_lpm * s.spray_time_s / 60.0 for _, s, _ in runs],
        area, move_speed_mps=st.move_speed_mps, setup_s=st.setup_s,
    )  # fmt: skip
    painted = np.asarray(share.target_station >= 0)
    covered = np.asarray(reach.any(axis=0))
    say(1.0, "done")
    return CoverResult(
        scene=scene, placement=placement, set_cover=sc, stations=stations, share=share,
        coat=coat, map=_union_map(targets, union, dry, share.target_station, W),
        unreached=target_regions(targets, ~covered, _why_not(placement)),
        unpainted=target_regions(targets, covered & ~painted), job=job,
        compute_time_s=time.perf_counter() - t0,
    )  # fmt: skip


def _why_not(placement: PlaceResult) -> list[str]:
    """Per target, the furthest any base got with the stream along its normal."""
    from ff3d.stations.reach import REASONS

    code = placement.study.code.copy()
    code[(code == REACHED) & (placement.study.direction > 1)] = 5  # reached only tilted
    rank = np.array([5, 1, 2, 3, 0, 4])
    best = np.argmax(rank[code.astype(np.int64)], axis=0)
    c = code[best, np.arange(code.shape[1])]
    names = {**REASONS, 5: "reached only with the stream tilted"}
    return [names[int(x)] for x in c]


def _step(scene: Scene) -> float:
    """Vertex spacing along curved passes: the path's own."""
    assert scene.path is not None
    return float(scene.path.spacing_m)


__all__ = ["CoverResult", "StationPlan", "cover", "planned_reach"]
