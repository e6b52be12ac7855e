"""``ff3d bench``: measure the planner, the exact check, the kinematics, the scaling with
scene size, the app and the REST API in one run, and print one table.

Every number is a median over repeated runs, and every comparison is measured side by
side in the same run (the machines are noisy; nothing here asserts a time). ``--json``
writes the numbers under the keys the performance issue names.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import io
import json
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from ff3d.data import scene_file
from ff3d.field import field_force_nb, kernel_fields
from ff3d.geometry import STACK_SIZE
from ff3d.planner import plan, prepare
from ff3d.scene import ObstacleSpec, Scene, load_scene

CASES = ("case1_ceiling", "case2_wall", "case3_ventilator")
PAPER_STEP_MS = 41.0  # MATLAB 7.1 on a Pentium 4 2.8 GHz: 63 s for 1530 steps (section 4)


def _median_time(fn: Callable[[], Any], repeats: int) -> float:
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
    """Steps, whole-plan time, time per step, exact-check time, and field vs FCL per step."""
    from ff3d.verify import verify

    scene = load_scene(scene_file(name))
    prep = prepare(scene)
    traj = plan(scene, prepared=prep)
    plan_s = _median_time(lambda: plan(scene, prepared=prep), repeats)
    verify_s = _median_time(lambda: verify(traj, prep), max(1, repeats // 2))
    field_s, fcl_s = field_vs_fcl(traj, prep, repeats)
    steps = traj.n_steps
    return {
        "steps": steps,
        "plan_ms": plan_s * 1e3,
        "step_us_median": plan_s / steps * 1e6,
        "verify_ms": verify_s * 1e3,
        "plan_and_verify_ms": (plan_s + verify_s) * 1e3,
        "field_us_median": field_s * 1e6,
        "fcl_us_median": fcl_s * 1e6,
    }


@nb.njit(cache=True)
def _fields_nb(foci, fields, obstacles, dt):  # pragma: no cover - compiled
    """Every protected link's field at every step with the step loop's own compiled
    function (:func:`ff3d.field.field_force_nb`: the min-Cx query warm-started by the
    last step's triangle, Cx, Er, the force), at the foci ``foci`` (T, F, 2, 3)."""
    _, _, _, kf, kp, er, speed_mode, er_floor, v_max, _ = fields
    n_f = foci.shape[1]
    hints = np.full((n_f, 2), -1, dtype=np.int64)
    prev_p1 = np.zeros((n_f, 3))
    stack = np.empty(STACK_SIZE + obstacles[0].shape[0], dtype=np.int64)
    point = np.empty(3)
    force = np.empty(3)
    total = 0.0
    for k in range(foci.shape[0]):
        for f in range(n_f):
            P1 = foci[k, f, 0]
            law = (kf[f], kp[f], er[f], speed_mode[f], er_floor[f], v_max[f])
            cx, _, _, _ = field_force_nb(
                P1, foci[k, f, 1], law, prev_p1, k > 0, dt, True, obstacles, hints, f, stack,
                point, force,
            )  # fmt: skip
            prev_p1[f] = P1
            total += cx + force[0]
    return total


def field_vs_fcl(traj, prep, repeats: int) -> tuple[float, float]:
    """Per-step time of the field evaluation (every protected link's min-Cx query, Cx, Er
    and force, with the step loop's compiled function) against an exact FCL distance query of the same links (their
    collision geometry; the stream as a capsule) against the same scene at the same
    configurations. Returns seconds per step for each."""
    import fcl

    obstacle_args = prep.geometry.obstacles.kernel_args()
    field_args = kernel_fields(prep.scene.fields, prep.field_link)
    foci = np.ascontiguousarray(traj.foci)
    dt = prep.scene.planner.dt_s

    def fields() -> None:
        _fields_nb(foci, field_args, obstacle_args, dt)

    # FCL: the protected links' own collision shapes
    robot = prep.robot
    link_of_field = [int(i) for i in prep.field_link]
    obstacles = []
    for i, m in enumerate(prep.geometry.meshes):
        bvh = fcl.BVHModel()
        bvh.beginModel(len(m.vertices), len(m.faces))
        bvh.addSubModel(
            np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int32)
        )
        bvh.endModel()
        T = prep.scene.obstacles[i].T_world_obstacle
        obstacles.append(fcl.CollisionObject(bvh, fcl.Transform(T[:3, :3], T[:3, 3])))
    bodies: list[
        tuple[int, Any, np.ndarray]
    ] = []  # (link or -1 for the stream, object, T_link_shape)
    for link in link_of_field:
        if link < 0:
            L = prep.scene.stream.length_m - prep.scene.stream.spot_margin_m
            bodies.append((-1, fcl.CollisionObject(fcl.Capsule(0.001, L)), np.eye(4)))
            continue
        for s in robot.collision:
            if s.link != link:
                continue
            geom = (
                fcl.Box(*s.size)
                if s.kind == "box"
                else fcl.Cylinder(*s.size)
                if s.kind == "cylinder"
                else fcl.Sphere(*s.size)
            )
            bodies.append((link, fcl.CollisionObject(geom), s.T_link_shape))
    Ts = robot.fk(traj.joints)
    R, spot, nozzle = traj.R_stream, traj.spot, traj.nozzle
    req = fcl.DistanceRequest()

    def exact() -> None:
        for k in range(len(Ts)):
            for link, obj, T_ls in bodies:
                if link < 0:
                    c = (
                        nozzle[k]
                        + 0.5 * (spot[k] - nozzle[k])
                        - 0.5 * prep.scene.stream.spot_margin_m * R[k][:, 2]
                    )
                    obj.setTransform(fcl.Transform(R[k], c))
                else:
                    T = Ts[k, link] @ T_ls
                    obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                for o in obstacles:
                    fcl.distance(obj, o, req, fcl.DistanceResult())

    n = len(Ts)
    return _median_time(fields, repeats) / n, _median_time(exact, max(1, repeats // 3)) / n


# --- kinematics -----------------------------------------------------------------------------


def bench_kinematics(repeats: int) -> dict[str, float]:
    from ff3d.data import robot_urdf
    from ff3d.ik import IKSolver
    from ff3d.robot import load_robot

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
        "ik_us_median": _median_time(ik_all, repeats) / n * 1e6,
        "fk_us_single": _median_time(fk_one, repeats) / n * 1e6,
        "fk_us_batched": _median_time(lambda: robot.fk(Q), repeats * 5) / n * 1e6,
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
        t = _median_time(lambda: plan(scene, prepared=prep), repeats)  # noqa: B023
        out.append(
            {
                "triangles": prep.geometry.obstacles.n_triangles,
                "step_us_median": t / traj.n_steps * 1e6,
                "max_joint_difference_rad": same,
            }
        )
    return out


# --- the faces --------------------------------------------------------------------------------


def _load_benchmark_module(name: str):
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", path)
    if spec is None or spec.loader is None:
        return None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def bench_app(quick: bool) -> dict[str, Any]:
    """The app's numbers (:mod:`app.measure`), in a process of their own so that its
    memory is the app's alone."""
    import subprocess

    cmd = [sys.executable, "-m", "app.measure", "--json"] + (["--quick"] if quick else [])
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"app measurement failed (exit {p.returncode}): {tail}"}
    out: dict[str, Any] = json.loads(lines[-1])
    return out


def bench_rest(quick: bool) -> dict[str, Any]:
    mod = _load_benchmark_module("bench_api")
    if mod is None or not hasattr(mod, "measure_api"):
        return {"error": "benchmarks/bench_api.py not found (run from a checkout)"}
    return mod.measure_api(quick=quick)


# --- the table ------------------------------------------------------------------------------


def run(quick: bool = False) -> dict[str, Any]:
    repeats = 3 if quick else 9
    result: dict[str, Any] = {"quick": quick, "cases": {}}
    for name in CASES:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        result["cases"][name] = bench_case(name, repeats)
    print("bench: kinematics ...", file=sys.stderr, flush=True)
    result.update(bench_kinematics(repeats))
    print("bench: scaling ...", file=sys.stderr, flush=True)
    result["scaling"] = bench_scaling(max(3, repeats // 2), quick)
    print("bench: app ...", file=sys.stderr, flush=True)
    app = bench_app(quick)
    result["app"] = app
    result["app_drag_to_plan_ms"] = app.get("drag_to_plan_ms")
    print("bench: REST API ...", file=sys.stderr, flush=True)
    rest = bench_rest(quick)
    result["rest"] = rest
    plan_ms = rest.get("rest_plan_ms") or {}
    result["rest_plan_ms"] = plan_ms.get("summary", {}).get("median")
    result["rest_plan_full_ms"] = plan_ms.get("full", {}).get("median")
    result["rest_batch_speedup"] = rest.get("rest_batch_speedup")
    return result


def table(r: dict[str, Any]) -> str:
    lines = ["ff3d bench" + (" (quick)" if r["quick"] else ""), ""]
    lines.append(
        f"{'case':18} {'steps':>6} {'plan ms':>9} {'us/step':>8} {'x paper':>8} {'verify ms':>10} {'plan+verify':>12} {'field us':>9} {'FCL us':>9} {'FCL/field':>10}"
    )
    for name, c in r["cases"].items():
        lines.append(
            f"{name:18} {c['steps']:6d} {c['plan_ms']:9.1f} {c['step_us_median']:8.1f} {PAPER_STEP_MS * 1e3 / c['step_us_median']:7.0f}x "
            f"{c['verify_ms']:10.1f} {c['plan_and_verify_ms']:11.1f}  {c['field_us_median']:9.2f} {c['fcl_us_median']:9.1f} {c['fcl_us_median'] / c['field_us_median']:9.0f}x"
        )
    lines += [
        "",
        f"IK {r['ik_us_median']:.2f} us/call   FK {r['fk_us_single']:.2f} us one at a time, {r['fk_us_batched']:.3f} us/config batched",
        "",
    ]
    lines.append("scaling (case 1, ceiling/wall/flank subdivided):")
    first = r["scaling"][0]["step_us_median"]
    for s in r["scaling"]:
        lines.append(
            f"  {s['triangles']:>9,d} triangles  {s['step_us_median']:7.1f} us/step  x{s['step_us_median'] / first:.2f}   (plan differs by {s['max_joint_difference_rad']:.1e} rad)"
        )
    app = r.get("app", {})
    lines.append("")
    if "error" in app:
        lines.append("app: " + app["error"])
    else:
        lines.append(
            f"app (case 1): obstacle drag -> re-planned plan drawn {app['drag_to_plan_ms']:.0f} ms"
            f" median (p90 {app['drag_to_plan_ms_p90']:.0f}), -> exactly verified "
            f"{app['drag_to_verified_ms']:.0f} ms ({app['drag_samples']} drags)"
        )
        lines.append(
            f"  a continuous drag at {app['continuous_drag_hz']:g} Hz: {app['continuous_drag_plans_drawn']} of "
            f"{app['continuous_drag_updates']} updates drawn (newer ones supersede), each "
            f"{app['continuous_drag_to_plan_ms']:.0f} ms median after its update "
            f"(p90 {app['continuous_drag_to_plan_ms_p90']:.0f})"
        )
        if "clients_error" in app:
            lines.append("  clients: " + app["clients_error"])
        else:
            lines.append(
                f"  playback at x{app['playback_speed']:g}: {app['bytes_per_s_per_client'] / 1e3:.1f} kB/s"
                f" per tab ({app['clients']} Chromium tabs); server memory "
                f"{app['server_rss_mib_no_client']:.0f} MiB, {app['server_rss_mib_3_clients']:.0f} MiB"
                f" with {app['clients']} tabs"
            )
    rest = r.get("rest", {})
    if "error" in rest:
        lines.append("REST: " + rest["error"])
    else:
        b = rest["rest_batch_s"]
        n = rest["batch_size"]
        lines += [
            f"REST ({rest['workers']} workers, case 1 verified): POST /plan summary only "
            f"{r['rest_plan_ms']:.0f} ms, full {r['rest_plan_full_ms']:.0f} ms (medians)",
            f"  {n} plans: one POST /plans {b['parallel']:.2f} s, {n} POST /plan one after "
            f"another {b['sequential']:.2f} s: throughput x{r['rest_batch_speedup']:.2f} "
            f"(pool alone, all workers vs 1: x{rest['rest_pool_speedup']:.2f})",
        ]
    return "\n".join(lines)


def main(quick: bool = False, json_path: str | None = None) -> int:
    r = run(quick=quick)
    print(table(r))
    if json_path:
        Path(json_path).write_text(json.dumps(r, indent=2, default=float))
        print(f"wrote {json_path}")
    return 0
