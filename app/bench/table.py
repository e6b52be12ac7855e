"""The table ``ff3d bench`` prints, from the numbers :func:`app.bench.run` returns."""

from __future__ import annotations

from typing import Any

from app.bench.engine import PAPER_STEP_MS


def table(r: dict[str, Any]) -> str:
    lines = ["ff3d bench" + (" (quick)" if r["quick"] else ""), ""]
    lines += _cases(r)
    lines += ["", _kinematics(r), ""]
    if "step_loop" in r:
        from app.bench.step_profile import lines as step_lines

        lines += [*step_lines(r["step_loop"]), ""]
    if "robots" in r:
        from app.bench.robots import table as robot_lines

        lines += [*robot_lines(r["robots"]), ""]
    lines += _scaling(r["scaling"])
    lines.append("")
    if "coverage" in r:
        from app.bench.coverage import lines as coverage_lines

        lines += [*coverage_lines(r["coverage"]), ""]
    if "long_plan" in r:
        from app.bench.scale import lines as long_lines

        lines += [*long_lines(r["long_plan"]), ""]
    if "startup" in r:
        from app.bench.startup import lines as startup_lines

        lines += [*startup_lines(r["startup"]), ""]
    lines += _app(r.get("app", {}))
    lines += _rest(r, r.get("rest", {}))
    lines += _sweep(r.get("sweep", {}))
    return "\n".join(lines)


def _cases(r: dict[str, Any]) -> list[str]:
    lines = [
        f"{'case':18} {'steps':>6} {'plan ms':>9} {'us/step':>8} {'x paper':>8} {'verify ms':>10} {'FCL twin ms':>12} {'plan+verify':>12} {'field us':>9} {'FCL us':>9} {'FCL/field':>10}"
    ]
    for name, c in r["cases"].items():
        twin = c.get("verify_ms_reference")
        twin_s = f"{twin:8.1f} x{twin / c['verify_ms']:<3.0f}" if twin else f"{'-':>12}"
        lines.append(
            f"{name:18} {c['steps']:6d} {c['plan_ms']:9.1f} {c['step_us_median']:8.1f} {PAPER_STEP_MS * 1e3 / c['step_us_median']:7.0f}x "
            f"{c['verify_ms']:10.1f} {twin_s} {c['plan_and_verify_ms']:11.1f}  {c['field_us_median']:9.2f} {c['fcl_us_median']:9.1f} {c['fcl_us_median'] / c['field_us_median']:9.0f}x"
        )
    return lines


def _kinematics(r: dict[str, Any]) -> str:
    return (
        f"IK {r['ik_us_median']:.2f} us/call   FK {r['fk_us_single']:.2f} us one at a time, "
        f"{r['fk_us_batched']:.3f} us/config batched"
    )


def _scaling(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["scaling (case 1, ceiling/wall/flank subdivided):"]
    first = rows[0]["step_us_median"]
    for s in rows:
        lines.append(
            f"  {s['triangles']:>9,d} triangles  {s['step_us_median']:7.1f} us/step  x{s['step_us_median'] / first:.2f}   (plan differs by {s['max_joint_difference_rad']:.1e} rad)"
        )
    return lines


def _app(app: dict[str, Any]) -> list[str]:
    if "error" in app:
        return ["app: " + app["error"]]
    lines = [
        f"app (case 1): obstacle drag -> re-planned plan drawn {app['drag_to_plan_ms']:.0f} ms"
        f" median (p90 {app['drag_to_plan_ms_p90']:.0f}), -> exactly verified "
        f"{app['drag_to_verified_ms']:.0f} ms ({app['drag_samples']} drags)",
        f"  a continuous drag at {app['continuous_drag_hz']:g} Hz: {app['continuous_drag_plans_drawn']} of "
        f"{app['continuous_drag_updates']} updates drawn (newer ones supersede), each "
        f"{app['continuous_drag_to_plan_ms']:.0f} ms median after its update "
        f"(p90 {app['continuous_drag_to_plan_ms_p90']:.0f})",
    ]
    if "clients_error" in app:
        lines.append("  clients: " + app["clients_error"])
    else:
        lines.append(
            f"  playback at x{app['playback_speed']:g}: {app['bytes_per_s_per_client'] / 1e3:.1f} kB/s"
            f" per tab ({app['clients']} Chromium tabs); server memory "
            f"{app['server_rss_mib_no_client']:.0f} MiB, {app['server_rss_mib_3_clients']:.0f} MiB"
            f" with {app['clients']} tabs"
        )
    from app.bench.viewer import click_lines

    return lines + click_lines(app)


def _rest(r: dict[str, Any], rest: dict[str, Any]) -> list[str]:
    if "error" in rest:
        return ["REST: " + rest["error"]]
    b = rest["rest_batch_s"]
    n = rest["batch_size"]
    return [
        f"REST ({rest['workers']} workers, case 1 verified): POST /plan summary only "
        f"{r['rest_plan_ms']:.0f} ms, full {r['rest_plan_full_ms']:.0f} ms (medians)",
        f"  {n} plans: one POST /plans {b['parallel']:.2f} s, {n} POST /plan one after "
        f"another {b['sequential']:.2f} s: throughput x{r['rest_batch_speedup']:.2f} "
        f"(pool alone, all workers vs 1: x{rest['rest_pool_speedup']:.2f})",
    ]


def _sweep(s: dict[str, Any]) -> list[str]:
    if not s:
        return []
    from app.bench.sweep import report_lines

    return report_lines(s)
