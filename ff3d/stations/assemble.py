"""One station's plan: its path planned patch by patch, each from the start configuration
that carries it through, joined by moves of the joints in front of the work, as one
trajectory that the exact check verifies whole.

A station's path visits several patches (:func:`ff3d.stations.split.station_path`). A
patch that faces another way may need the arm in another configuration (another
shoulder, elbow or wrist branch, a wrist turned the other way), which no continuous move
of the spot and the stream gives. So the path is cut at each transit between patches
(the piece before ends once off its surface and out in front of the work, the next
starts just off its own, :func:`pieces_of`): every piece (a patch's raster) is planned with the coverage planner
(:func:`ff3d.planning.planner.plan_path`) from each IK solution of its first pose in turn
(the most margin to the joint limits first) until one carries it to its end, and between
two pieces the joints move from the one's last configuration to the next one's first, at
half their speed limits, spray off (the spot then is where the stream points, off the
path; the spray is off and there is no stream, so the exact check has none to check):
straight where the exact check finds that clear, else along a path RRT-Connect finds
(:mod:`ff3d.stations.moves`). The trajectory's ``extra`` says
where (``reconfigurations``: first and last step of each joint move, and whether a clear
one was found) and how each piece went (``pieces``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import Any

import numpy as np

from ff3d.coverage.rasters import CoveragePath
from ff3d.coverage.speed import COAT_SPEED_ITERATIONS, coat_speed_fractions, integrate_speed
from ff3d.coverage.surface import RefinedSurface
from ff3d.errors import IKError
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.arm import limit_margin
from ff3d.planning.path import PlannedPath, planned_coverage
from ff3d.planning.planner import plan_path, plan_path_along, prepare
from ff3d.planning.trajectory import IKFailure, PreparedPlan, Trajectory
from ff3d.scene import Scene
from ff3d.scene.stations import StationsSpec
from ff3d.stations.moves import JointSpace, joint_move
from ff3d.stations.split import rolled
from ff3d.stations.study import reach_model, rolls_of
from ff3d.verification.check import verify

#: Joint moves between pieces run at this fraction of each joint's speed limit.
MOVE_SPEED_FRACTION = 0.5


def pieces_of(cp: CoveragePath) -> list[tuple[int, int]]:
    """``(first vertex, last vertex)`` of each patch's raster in a station's path: the
    path cut at each transit between patches (the joints move there instead)."""
    transits: list[list[int]] = []
    for f, t, label in cp.legs:
        if not label.startswith("transit to "):
            continue
        if transits and transits[-1][1] == f:
            transits[-1][1] = t  # the transit's next leg
        else:
            transits.append([f, t])
    out, first = [], 0
    for f, t in transits:
        out.append((first, f))
        first = t
    out.append((first, len(cp.points) - 1))
    return [(a, b) for a, b in out if b > a]


def slice_path(cp: CoveragePath, a: int, b: int) -> CoveragePath:
    """Vertices ``a`` to ``b`` of a coverage path, as a path of their own."""
    spray = cp.spray[a : b + 1].copy()
    spray[-1] = False
    corners = cp.corners[(cp.corners >= a) & (cp.corners <= b)] - a
    legs = tuple(
        (max(f, a) - a, min(t, b) - a, label) for f, t, label in cp.legs if t > a and f < b
    )
    return CoveragePath(
        points=cp.points[a : b + 1], directions=cp.directions[a : b + 1],
        across=cp.across[a : b + 1], spray=spray,
        corners=np.unique(np.concatenate([[0, b - a], corners])).astype(np.int64),
        legs=legs, layout=cp.layout,
    )  # fmt: skip


def _starts(prep: PreparedPlan, path: PlannedPath) -> list[FloatArray]:
    """The IK solutions of the path's first pose, the most margin to the limits first."""
    scene = prep.scene
    spot, R = path.sample(0.0)
    T = tf.make_pose(R, spot - scene.stream.length_m * R[:, 2]) @ tf.invert(
        scene.robot.T_flange_nozzle
    )
    r = prep.robot
    try:
        sols = prep.ik.solve_all(T, wrap_near=0.5 * (r.lower + r.upper))
    except IKError:
        return [np.asarray(r.home, dtype=np.float64)]
    return sorted((np.asarray(q) for q in sols), key=lambda q: -limit_margin(r, q))


def _too_fast(prep: PreparedPlan, traj: Trajectory) -> int:
    """How many steps move a joint faster than its limit."""
    if traj.n_steps < 2:
        return 0
    v = np.abs(np.diff(traj.joints, axis=0)) / prep.scene.planner.dt_s
    return int(np.sum(np.any(v > prep.robot.velocity_limits, axis=1)))


def _hit(space: JointSpace, traj: Trajectory, k: int) -> bool:
    """Whether step k of a plan collides: the robot and the gun come within the
    clearance of an obstacle (at its first step: touch one), or the stream touches one.
    The first step is the planned stream's pose, which the fields have not turned yet: in
    an inside corner it may lie within the clearance (of a flange, say), and the fields
    turn it clear in the steps after; asking the clearance of it would drop the corner's
    pass whole."""
    q = traj.joints[k]
    robot = space.touching(q) if k == 0 else not space.clear(q)
    return robot or space.stream_touches(q, traj.nozzle[k], traj.spot[k])


def _hits(space: JointSpace, traj: Trajectory) -> int:
    """How many of a plan's configurations collide (:func:`_hit`; every other step, and
    the last)."""
    idx = list(range(0, traj.n_steps, 2)) + ([traj.n_steps - 1] if traj.n_steps else [])
    return sum(_hit(space, traj, k) for k in idx)


def _first_hit(space: JointSpace, traj: Trajectory) -> int | None:
    """The first of a plan's configurations that collides (as :func:`_hits` looks), or
    None."""
    idx = list(range(0, traj.n_steps, 2)) + ([traj.n_steps - 1] if traj.n_steps else [])
    return next((k for k in idx if _hit(space, traj, k)), None)


def _plan_piece(prep: PreparedPlan, paths: list[PlannedPath], space: JointSpace) -> tuple[Trajectory, int, int]:  # fmt: skip
    """The piece planned along each of ``paths`` (the tool as planned, then turned about
    the stream by each other roll) from each start in turn: the first plan that completes
    within the joints' speed limits and free of collision (the robot's, by the exact
    check's static kernel); else the best (completed, fewest colliding, fewest steps too
    fast, farthest). Returns it, which path it followed and how many plans were tried."""
    best: tuple[tuple[int, int, int, int], Trajectory, int] | None = None
    tried = 0
    for i, path in enumerate(paths):
        for q in _starts(prep, path):
            tried += 1
            robot = dataclasses.replace(prep.scene.robot, home=tuple(float(x) for x in q), auto_home=False)  # fmt: skip
            scene = prep.scene.replace(robot=robot)
            p = dataclasses.replace(prep, scene=scene, robot=prep.robot.with_home(q), path=path)
            traj = plan_path(scene, prepared=p)
            fast = _too_fast(prep, traj)
            hits = _hits(space, traj) if traj.completed and fast == 0 else traj.n_steps
            if traj.completed and fast == 0 and hits == 0:
                return traj, i, tried
            key = (0 if traj.completed else 1, hits, fast, -traj.n_steps)
            if best is None or key < best[0]:
                best = (key, traj, i)
    assert best is not None
    return best[1], best[2], tried


def _rolls(cp: CoveragePath, n_rolls: int) -> list[CoveragePath]:
    """The piece with the tool as planned, then turned about the stream by each other
    roll (a round spray lays the same film whatever its roll)."""
    return [cp] + [dataclasses.replace(cp, across=rolled(cp.directions, cp.across, r, n_rolls)) for r in range(1, n_rolls)]  # fmt: skip


def joint_space(prep: PreparedPlan) -> JointSpace:
    """The station's arm for its joint moves (:mod:`ff3d.stations.moves`)."""
    scene, robot = prep.scene, prep.robot
    spec = scene.stations or StationsSpec(area=((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))
    kin = (np.asarray(robot.T_world_base, dtype=np.float64), robot.Ts_parent_joint, robot.axes, robot.joint_of_link)  # fmt: skip
    return JointSpace(reach_model(scene, prep.geometry, spec), kin, robot.lower, robot.upper)


def _line(prep: PreparedPlan, qs: list[FloatArray]) -> FloatArray:
    """The steps of straight joint moves through ``qs`` at :data:`MOVE_SPEED_FRACTION` of
    the speed limits, ``(n, 6)``: every via, not the first configuration, not the last."""
    robot, dt = prep.robot, prep.scene.planner.dt_s
    v = np.where(np.isfinite(robot.velocity_limits), robot.velocity_limits, 1.0)
    out = []
    for a, b in itertools.pairwise(qs):
        n = max(1, math.ceil(float(np.max(np.abs(b - a) / (MOVE_SPEED_FRACTION * v))) / dt))
        out.append(a + (np.arange(1, n + 1) / n)[:, None] * (b - a))
    return np.concatenate(out)[:-1]


def _move(prep: PreparedPlan, space: JointSpace, q0: FloatArray, q1: FloatArray, s0: float, s1: float, seed: int) -> tuple[dict[str, FloatArray], bool]:  # fmt: skip
    """The steps strictly between ``q0`` and ``q1`` of a clear joint move
    (:func:`ff3d.stations.moves.joint_move`): joints, nozzle, the spot (the spray is off:
    no stream, the spot ``stream.spot_margin_m`` in front of the nozzle, where the exact
    check's stream body ends), arc length (``s0`` to ``s1``); and whether it is clear."""
    scene, robot = prep.scene, prep.robot
    via, clear = joint_move(space, q0, q1, seed)
    q = _line(prep, via)
    T = (robot.fk(q)[:, -1] if len(q) else np.zeros((0, 4, 4))) @ np.asarray(scene.robot.T_flange_nozzle)  # fmt: skip
    nozzle, R = T[:, :3, 3], T[:, :3, :3]
    f = (np.arange(1, len(q) + 1) / (len(q) + 1)) if len(q) else np.zeros(0)
    sv = s0 + f * (s1 - s0)
    return {
        "q": q, "nozzle": nozzle, "R": R, "spot": nozzle + scene.stream.spot_margin_m * R[:, :, 2],
        "s": sv, "R_planned": prep.path.sample(sv)[1] if len(sv) else np.zeros((0, 3, 3)),
    }, clear  # fmt: skip


def _empty_rows(n: int, F: int) -> dict[str, Any]:
    """What a joint move's steps hold for the fields: no force, no obstacle found."""
    return {
        "foci": np.full((n, F, 2, 3), np.nan), "cx": np.full((n, F), np.nan),
        "er": np.zeros((n, F)), "force": np.zeros((n, F, 3)),
        "min_point": np.full((n, F, 3), np.nan), "min_obstacle": np.full((n, F), -1, dtype=np.int64),
        "moment": np.zeros((n, 3)), "branch": np.zeros(n, dtype=np.int64),
        "jl_torque": np.zeros((n, 6)), "jl_moment": np.zeros((n, 3)),
    }  # fmt: skip


def _rows(traj: Trajectory, offset: float) -> dict[str, Any]:
    F = len(traj.field_names)
    T = traj.n_steps
    return {
        "q": traj.joints, "nozzle": traj.nozzle, "R": traj.R_stream, "spot": traj.spot,
        "s": traj.s + offset, "R_planned": traj.R_planned, "length": traj.lengths,
        "foci": traj.foci, "cx": traj.cx, "er": traj.er, "force": traj.force,
        "min_point": traj.min_point, "min_obstacle": traj.min_obstacle, "moment": traj.moment,
        "branch": traj.branch,
        "jl_torque": traj.joint_limit_torque if traj.joint_limit_torque is not None else np.zeros((T, 6)),
        "jl_moment": traj.joint_limit_moment if traj.joint_limit_moment is not None else np.zeros((T, 3)),
        "F": F,
    }  # fmt: skip


#: The station's coat-speed least squares stops after this many iterations of its
#: active-set solver (each one sparse solve; it usually settles in under ten).
COAT_SPEED_MAX_ITER = 40

#: A raster whose plan breaks (an IK failure, a joint too fast) is cut at the turn-around
#: before the break at most this many times.
MAX_CUTS = 8


def _bad_step(prep: PreparedPlan, traj: Trajectory) -> int | None:
    """The first step where the plan breaks: where it stopped, or the first step too
    fast for a joint; None if it is whole."""
    if traj.n_steps > 1:
        v = np.abs(np.diff(traj.joints, axis=0)) / prep.scene.planner.dt_s
        fast = np.nonzero(np.any(v > prep.robot.velocity_limits, axis=1))[0]
        if len(fast):
            return int(fast[0])
    return traj.n_steps if not traj.completed else None


def _turn_before(cp: CoveragePath, full: PlannedPath, a: int, b: int, s_bad: float) -> int | None:
    """The last spray-off segment of vertices ``a`` .. ``b`` that ends before arc length
    ``s_bad`` (global): its first vertex, or None."""
    off = [i for i in range(a + 1, b) if not cp.spray[i] and full.s[i + 1] <= s_bad]
    return off[-1] if off else None


def _turn_after(cp: CoveragePath, full: PlannedPath, a: int, b: int, s_bad: float) -> int | None:
    off = [i for i in range(a, b) if not cp.spray[i] and full.s[i] >= s_bad]
    return off[0] if off else None


def _plan_span(prep: PreparedPlan, space: JointSpace, cp: CoveragePath, full: PlannedPath, a: int, b: int, cuts: int) -> list[tuple[Trajectory, int, dict[str, Any]]]:  # fmt: skip
    """Vertices ``a`` .. ``b`` planned, cut at the turn-around before each break (and the
    rest planned anew: :data:`MAX_CUTS` at most): ``(plan, first vertex, record)`` each."""
    piece = slice_path(cp, a, b)
    paths = [planned_coverage(p) for p in _rolls(piece, rolls_of(prep.scene))]
    traj, roll, tried = _plan_piece(prep, paths, space)
    traj.extra["piece_path"] = paths[roll]
    bad = _bad_step(prep, traj)
    # no plan tried was clear: the first collision breaks it like an IK failure (a piece
    # is never kept colliding; what it leaves unpainted is reported as such)
    hit = _first_hit(space, traj)
    if hit is not None and (bad is None or hit < bad):
        bad = hit
    failure = traj.ik_failure.message if traj.ik_failure is not None else None
    if failure is None and hit is not None and hit == bad:
        failure = f"the robot or the stream collides at step {hit} in every plan tried"
    rec = {"first_vertex": a, "last_vertex": b, "roll": int(roll), "plans_tried": tried,
           "completed": bad is None, "failure": failure}  # fmt: skip
    if bad is None or cuts >= MAX_CUTS:
        return [(traj, a, rec)]
    s_bad = float(full.s[a]) + float(traj.s[min(bad, traj.n_steps - 1)]) if traj.n_steps else float(full.s[a])  # fmt: skip
    i = _turn_before(cp, full, a, b, s_bad)
    if i is not None:  # keep the plan up to that turn-around, plan the rest anew
        keep = int(np.searchsorted(traj.s, float(full.s[i] - full.s[a]), side="right"))
        rec.update(last_vertex=i, completed=True, cut="at the turn-around before a break")
        return [(_head(traj, keep), a, rec), *_plan_span(prep, space, cp, full, i + 1, b, cuts + 1)]
    j = _turn_after(cp, full, a, b, s_bad)  # the break is in the first pass: skip past it
    rec.update(cut="the first pass broke: painted up to the break")
    head = [(_head(traj, bad), a, rec)] if bad > 0 else []
    return head + (
        _plan_span(prep, space, cp, full, j + 1, b, cuts + 1) if j is not None and j + 1 < b else []
    )


def _head(traj: Trajectory, n: int) -> Trajectory:
    """The first ``n`` steps of a plan, complete as far as they go."""
    keys = ("time", "s", "spot", "R_stream", "R_planned", "joints", "nozzle", "foci", "cx",
            "er", "force", "min_point", "min_obstacle", "moment", "branch")  # fmt: skip
    cut = {k: getattr(traj, k)[:n] for k in keys}
    for k in ("stream_length", "joint_limit_torque", "joint_limit_moment"):
        v = getattr(traj, k)
        cut[k] = None if v is None else v[:n]
    return dataclasses.replace(
        traj, **cut, ik_failure=None, planned_steps=n, extra=dict(traj.extra)
    )


Run = tuple[Trajectory, int, dict[str, Any]]


def plan_station(
    scene: Scene,
    cp: CoveragePath,
    *,
    coat_surface: RefinedSurface | None = None,
    coat_background_m: FloatArray | None = None,
) -> tuple[Trajectory, PreparedPlan]:
    """The station's whole path planned piece by piece and joined (module docstring),
    exactly checked (``trajectory.verification``); ``scene``'s base is the station's.

    With ``scene.planner.coat_speed`` and a ``coat_surface`` (the map weighted where the
    station's own film must be on target: its share away from its seams), the pieces are
    planned again with the spot speed that evens that film out (least squares over the
    whole station: :func:`ff3d.coverage.speed.coat_speed_fractions`, so that a face's
    passes make up for its neighbour's overspray), :data:`COAT_SPEED_ITERATIONS` times;
    ``coat_background_m`` (V,): the film other stations laid on that map already."""
    t0 = time.perf_counter()
    full = planned_coverage(cp)
    plain = scene.replace(planner=dataclasses.replace(scene.planner, coat_speed=False))
    prep = prepare(plain, path=full)
    space = joint_space(prep)
    runs = [run for a, b in pieces_of(cp) for run in _plan_span(prep, space, cp, full, a, b, 0)]
    t_pieces = time.perf_counter() - t0
    traj = _assembled(scene, prep, space, cp, full, runs, t0)
    timing = {
        "pieces_s": t_pieces,
        "moves_s": time.perf_counter() - t0 - t_pieces,
        "coat_speed_s": 0.0,
    }
    cfg = scene.planner
    for _ in range(COAT_SPEED_ITERATIONS if cfg.coat_speed and coat_surface is not None else 0):
        coat = traj.coat
        if coat is None or coat_surface is None:
            break
        coat = dataclasses.replace(coat, surface=coat_surface)
        t1 = time.perf_counter()
        f = coat_speed_fractions(
            coat, traj.s, traj.spray_on, cfg.speed_mps, cfg.dt_s, cfg.coat_speed_min,
            cfg.coat_speed_max, max_iter=COAT_SPEED_MAX_ITER,
            background_um=None if coat_background_m is None else coat_background_m * 1e6,
        )  # fmt: skip
        timing["coat_speed_s"] += time.perf_counter() - t1
        runs = _replanned(prep, space, runs, traj, f)
        traj = _assembled(scene, prep, space, cp, full, runs, t0)
    t1 = time.perf_counter()
    traj.verification = verify(traj, prep)
    traj.extra["timing"] = {
        **timing,
        "verify_s": time.perf_counter() - t1,
        "total_s": time.perf_counter() - t0,
    }
    return traj, prep


def _replanned(prep: PreparedPlan, space: JointSpace, runs: list[Run], traj: Trajectory, f: FloatArray) -> list[Run]:  # fmt: skip
    """Every piece planned again from its start along its path at the speed fractions
    ``f`` (T,) of the station's steps (a piece whose new plan breaks or collides keeps
    its old one)."""
    cfg = prep.scene.planner
    out = []
    for (old, first, rec), k in zip(runs, traj.extra["piece_steps"]):
        n = old.n_steps
        fk = f[k : k + n] if k >= 0 else f[:0]
        path = old.extra.get("piece_path")
        if n < 2 or path is None or len(fk) != n:
            out.append((old, first, rec))
            continue
        s_new = integrate_speed(old.s, fk, cfg.speed_mps, cfg.dt_s, float(old.s[-1]))
        robot = dataclasses.replace(prep.scene.robot, home=tuple(float(x) for x in old.joints[0]), auto_home=False)  # fmt: skip
        scene = prep.scene.replace(robot=robot)
        p = dataclasses.replace(
            prep, scene=scene, robot=prep.robot.with_home(old.joints[0]), path=path
        )
        new = plan_path_along(scene, p, s_new)
        whole = _bad_step(prep, new) is None or (not rec["completed"] and new.n_steps >= n)
        if whole and _first_hit(space, new) is None:
            new.extra["piece_path"] = path
            out.append((new, first, {**rec, "coat_speed": True}))
        else:
            out.append((old, first, rec))
    return out


def _assembled(scene: Scene, prep: PreparedPlan, space: JointSpace, cp: CoveragePath, full: PlannedPath, runs: list[Run], t0: float) -> Trajectory:  # fmt: skip
    """The pieces joined by the joint moves between them, as one trajectory."""
    F = len(scene.fields)
    rows: list[dict[str, Any]] = []
    moves: list[tuple[int, int, bool]] = []
    info: list[dict[str, Any]] = []
    at: list[int] = []
    failure: IKFailure | None = None
    steps = planned = 0
    last_s = 0.0
    for traj, first, rec in runs:
        info.append(rec)
        if not traj.n_steps:
            at.append(-1)
            continue
        s0 = float(full.s[first])
        if rows:  # the joints move while the spray is off: from last_s to the piece
            m, clear = _move(prep, space, rows[-1]["q"][-1], traj.joints[0], last_s, s0, len(moves))  # fmt: skip
            if len(m["q"]):
                moves.append((steps, steps + len(m["q"]) - 1, clear))
                length = np.full(len(m["q"]), scene.stream.spot_margin_m)
                rows.append({**m, "length": length, **_empty_rows(len(m["q"]), F), "F": F})
                steps += len(m["q"])
                planned += len(m["q"])
        if not rec["completed"] and failure is None:
            failure = _failure(scene, traj, rec, steps)
        at.append(steps)
        rows.append(_rows(traj, s0))
        steps += traj.n_steps
        planned += traj.planned_steps
        last_s = _off_after(cp, full, first, float(s0 + traj.s[-1]))
    if not rows:
        raise IKError(failure.message if failure is not None else "the station's path has no step")
    traj = _joined(scene, prep, rows, failure, planned, t0)
    traj.extra["reconfigurations"] = moves
    traj.extra["pieces"] = [dict(r) for r in info]
    traj.extra["piece_steps"] = at
    return traj


def _off_after(cp: CoveragePath, full: PlannedPath, first: int, s: float) -> float:
    """Where the spray is next off from arc length ``s`` (a joint move's arc length runs
    from there, so that the spray stays off while the joints move)."""
    i = int(np.clip(np.searchsorted(full.s, s, side="right") - 1, first, len(full.s) - 2))
    while i < len(full.s) - 1 and cp.spray[i]:
        i += 1
    return max(s, float(full.s[min(i, len(full.s) - 1)]))


def _failure(scene: Scene, traj: Trajectory, rec: dict[str, Any], steps: int) -> IKFailure:
    """The station's first failure: a piece that did not paint all of its part."""
    why = rec["failure"] or "a joint would move faster than its limit"
    k = steps + traj.n_steps
    return IKFailure(
        step=k, time_s=k * scene.planner.dt_s, reason="incomplete",
        message=f"station step {k}: the raster of vertices {rec['first_vertex']}..{rec['last_vertex']} broke ({why}); {rec.get('cut', '')}",
        waypoint=int(rec["first_vertex"]), segment=(int(rec["first_vertex"]), int(rec["last_vertex"])),
    )  # fmt: skip


def _joined(scene: Scene, prep: PreparedPlan, rows: list[dict[str, Any]], failure: IKFailure | None, planned: int, t0: float) -> Trajectory:  # fmt: skip
    cat = lambda key: np.concatenate([r[key] for r in rows])  # noqa: E731
    n = sum(len(r["q"]) for r in rows)
    return Trajectory(
        scene=scene, path=prep.path, field_names=tuple(f.name for f in scene.fields),
        obstacle_names=prep.geometry.obstacles.names, time=np.arange(n) * scene.planner.dt_s,
        s=cat("s"), spot=cat("spot"), R_stream=cat("R"), R_planned=cat("R_planned"),
        joints=cat("q"), nozzle=cat("nozzle"), foci=cat("foci"), cx=cat("cx"), er=cat("er"),
        force=cat("force"), min_point=cat("min_point"), min_obstacle=cat("min_obstacle"),
        moment=cat("moment"), branch=cat("branch"), planned_steps=planned,
        compute_time_s=time.perf_counter() - t0, ik_failure=failure, stream_length=cat("length"),
        joint_limit_torque=cat("jl_torque"), joint_limit_moment=cat("jl_moment"),
        prepare_s=prep.prepare_s, plan_s=time.perf_counter() - t0 - prep.prepare_s,
    )  # fmt: skip


__all__ = ["MOVE_SPEED_FRACTION", "pieces_of", "plan_station", "slice_path"]
