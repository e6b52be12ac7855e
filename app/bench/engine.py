"""The engine's numbers for ``ff3d bench``: the planner and the exact check per paper
case, the field evaluation against an exact FCL distance query, the kinematics, and the
time per step as the obstacles get more triangles."""

from __future__ import annotations

import dataclasses
import io
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.data import scene_file
from ff3d.geometry.focal import STACK_SIZE, focal_work
from ff3d.pipeline.plan import plan
from ff3d.planning.field import field_force_nb, kernel_fields
from ff3d.planning.planner import prepare
from ff3d.scene import ObstacleSpec, Scene, load_scene

# this module's kernel inlines the field query: keyed on every kernel source (ff3d._compile)
key_on_sources(__file__)

CASES = ("case1_ceiling", "case2_wall", "case3_ventilator")
PAPER_STEP_MS = 41.0  # MATLAB 7.1 on a Pentium 4 2.8 GHz: 63 s for 1530 steps (section 4)


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    """Median wall time of ``fn()`` in seconds (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


# --- the planner and the exact check, per case ---------------------------------------------


def bench_case(name: str, repeats: int) -> dict[str, Any]:
    """Steps, whole-plan time, time per step, the exact check (the compiled one and its
    FCL twin, round one's check, side by side), and field vs FCL per step."""
    from ff3d.verification.check import verify, verify_reference

    scene = load_scene(scene_file(name))
    prep = prepare(scene)
    traj = plan(scene, prepared=prep)
    plan_s = median_time(lambda: plan(scene, prepared=prep), repeats)
    verify_s = median_time(lambda: verify(traj, prep), repeats)
    reference_s = median_time(lambda: verify_reference(traj, prep), max(1, repeats // 3))
    field_s, fcl_s = field_vs_fcl(traj, prep, repeats)
    steps = traj.n_steps
    return {
        "steps": steps,
        "plan_ms": plan_s * 1e3,
        "step_us_median": plan_s / steps * 1e6,
        "verify_ms": verify_s * 1e3,
        "verify_ms_reference": reference_s * 1e3,
        "verify_speedup": reference_s / verify_s,
        "plan_and_verify_ms": (plan_s + verify_s) * 1e3,
        "field_us_median": field_s * 1e6,
        "fcl_us_median": fcl_s * 1e6,
    }


@nb.njit(cache=True)
def _fields_nb(foci, fields, obstacles, dt):  # pragma: no cover - compiled
    """Every protected link's field at every step with the step loop's own compiled
    function (:func:`ff3d.planning.field.field_force_nb`: the min-Cx query warm-started by the
    last step's triangle, Cx, Er, the force), at the foci ``foci`` (T, F, 2, 3)."""
    _, _, _, kf, kp, er, speed_mode, er_floor, v_max, _ = fields
    n_f = foci.shape[1]
    hints = np.full((n_f, 2), -1, dtype=np.int64)
    prev_p1 = np.zeros((n_f, 3))
    stack = np.empty(STACK_SIZE + obstacles[0].shape[0], dtype=np.int64)
    work = focal_work(obstacles[0].shape[0])
    point = np.empty(3)
    force = np.empty(3)
    total = 0.0
    for k in range(foci.shape[0]):
        for f in range(n_f):
            P1 = foci[k, f, 0]
            law = (kf[f], kp[f], er[f], speed_mode[f], er_floor[f], v_max[f])
            cx, _, _, _ = field_force_nb(
                P1, foci[k, f, 1], law, prev_p1, k > 0, dt, True, obstacles, hints, f, stack,
                work, point, force,
            )  # fmt: skip
            prev_p1[f] = P1
            total += cx + force[0]
    return total


def _fcl_obstacles(prep) -> list[Any]:
    """The scene's obstacle meshes as FCL objects at their poses."""
    import fcl

    out = []
    for spec, m in zip(prep.scene.obstacles, prep.geometry.meshes, strict=True):
        bvh = fcl.BVHModel()
        bvh.beginModel(len(m.vertices), len(m.faces))
        bvh.addSubModel(
            np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int32)
        )
        bvh.endModel()
        T = spec.T_world_obstacle
        out.append(fcl.CollisionObject(bvh, fcl.Transform(T[:3, :3], T[:3, 3])))
    return out


def _fcl_bodies(prep) -> list[tuple[int, Any, np.ndarray]]:
    """The protected links' own collision shapes as FCL objects, ``(link, object,
    T_link_shape)``; the stream (link -1) as a thin capsule of its field's length."""
    import fcl

    bodies: list[tuple[int, Any, np.ndarray]] = []
    for link in (int(i) for i in prep.field_link):
        if link < 0:
            L = prep.scene.stream.length_m - prep.scene.stream.spot_margin_m
            bodies.append((-1, fcl.CollisionObject(fcl.Capsule(0.001, L)), np.eye(4)))
            continue
        for s in prep.robot.collision:
            if s.link == link:
                kind = {"box": fcl.Box, "cylinder": fcl.Cylinder}.get(s.kind, fcl.Sphere)
                bodies.append((link, fcl.CollisionObject(kind(*s.size)), s.T_link_shape))
    return bodies


def field_vs_fcl(traj, prep, repeats: int) -> tuple[float, float]:
    """Per-step time of the field evaluation (every protected link's min-Cx query, Cx, Er
    and force, with the step loop's compiled function) against an exact FCL distance
    query of the same links (their collision geometry; the stream as a capsule) against
    the same scene at the same configurations. Returns seconds per step for each."""
    import fcl

    obstacle_args = prep.geometry.obstacles.kernel_args()
    field_args = kernel_fields(prep.scene.fields, prep.field_link)
    foci = np.ascontiguousarray(traj.foci)
    dt = prep.scene.planner.dt_s

    def fields() -> None:
        _fields_nb(foci, field_args, obstacle_args, dt)

    obstacles, bodies = _fcl_obstacles(prep), _fcl_bodies(prep)
    Ts = prep.robot.fk(traj.joints)
    R, spot, nozzle = traj.R_stream, traj.spot, traj.nozzle
    margin = prep.scene.stream.spot_margin_m
    req = fcl.DistanceRequest()

    def exact() -> None:
        for k in range(len(Ts)):
            for link, obj, T_ls in bodies:
                if link < 0:
                    c = nozzle[k] + 0.5 * (spot[k] - nozzle[k]) - 0.5 * margin * R[k][:, 2]
                    obj.setTransform(fcl.Transform(R[k], c))
                else:
                    T = Ts[k, link] @ T_ls
                    obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                for o in obstacles:
                    fcl.distance(obj, o, req, fcl.DistanceResult())

    n = len(Ts)
    return median_time(fields, repeats) / n, median_time(exact, max(1, repeats // 3)) / n


# --- kinematics -----------------------------------------------------------------------------


def bench_kinematics(repeats: int) -> dict[str, float]:
    from ff3d.data import robot_urdf
    from ff3d.kinematics.ik import IKSolver
    from ff3d.kinematics.robot import load_robot

    robot = load_robot(robot_urdf("denso_vs6556"))
    ik = IKSolver(robot)
    rng = np.random.default_rng(0)
    Q = robot.random_configurations(1000, rng)
    poses = robot.fk(Q)[:, -1]
    n = len(Q)

    def ik_all() -> None:
        for q, T in zip(Q, poses):
            ik.solve(T, q_prev=q)

    def fk_one() -> None:
        for q in Q:
            robot.fk(q)

    return {
        "ik_us_median": median_time(ik_all, repeats) / n * 1e6,
        "fk_us_single": median_time(fk_one, repeats) / n * 1e6,
        "fk_us_batched": median_time(lambda: robot.fk(Q), repeats * 5) / n * 1e6,
    }


# --- scaling with the number of obstacle triangles ------------------------------------------


def bench_scaling(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """Case 1 with its ceiling, wall and flank subdivided (same surfaces, more triangles):
    time per step from about 1,000 to about 1,000,000 triangles. The plans are identical,
    which is checked and reported."""
    import trimesh

    from ff3d.scene import SceneGeometry

    base = load_scene(scene_file("case1_ceiling"))
    geom = SceneGeometry(base)
    levels = [(3, 2, 2), (4, 3, 3), (5, 4, 4), (6, 5, 5), (7, 6, 6), (8, 7, 6)]
    if quick:
        levels = [levels[0], levels[2], levels[4]]
    out = []
    reference = None
    for subdiv in levels:
        obstacles = []
        for o, m in zip(base.obstacles, geom.meshes):
            k = {"ceiling": subdiv[0], "wall": subdiv[1], "flank": subdiv[2]}.get(o.name, 0)
            if k == 0:
                obstacles.append(o)
                continue
            mesh = trimesh.Trimesh(m.vertices, m.faces)
            for _ in range(k):
                mesh = mesh.subdivide()
            buf = io.BytesIO()
            mesh.export(buf, file_type="ply")
            obstacles.append(
                ObstacleSpec(
                    name=o.name,
                    shape="mesh",
                    mesh_data=buf.getvalue(),
                    mesh_format="ply",
                    T_world_obstacle=o.T_world_obstacle,
                    work_surface=o.work_surface,
                    color=o.color,
                )
            )
        scene: Scene = dataclasses.replace(base, obstacles=tuple(obstacles))
        prep = prepare(scene)
        traj = plan(scene, prepared=prep)
        if reference is None:
            reference = traj
        same = (
            float(np.abs(traj.joints - reference.joints).max())
            if traj.n_steps == reference.n_steps
            else math.inf
        )
        t = median_time(lambda: plan(scene, prepared=prep), repeats)  # noqa: B023
        out.append(
            {
                "triangles": prep.geometry.obstacles.n_triangles,
                "step_us_median": t / traj.n_steps * 1e6,
                "max_joint_difference_rad": same,
            }
        )
    return out
