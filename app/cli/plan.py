"""``ff3d plan``, ``check``, ``scenes`` and ``export-scene``: plan a scene and write its
files, validate one, list them, write one's obstacles as GLB.

``plan`` and ``check`` say which waypoints and stretches of the path are out of reach
before planning (:mod:`ff3d.planning.reach`). ``plan`` tries the remedies where the exact
check finds a collision (:mod:`ff3d.pipeline.remedies`; ``--no-remedies`` keeps the
scene's own plan) and prints every warning of the summary. Exit codes: 0 done (a plan that completed,
even with collisions, which are reported), 1 a plan stopped by an IK failure (``check``:
a path the arm does not reach everywhere), 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import TYPE_CHECKING

from app.cli.common import (
    EXIT_IK_FAILURE,
    EXIT_OK,
    SCENE_HELP,
    CLIError,
    Command,
    read_scene,
    written,
)
from ff3d.data import list_scenes

if TYPE_CHECKING:
    from ff3d.planning.reach import ReachReport
    from ff3d.planning.trajectory import PreparedPlan, Trajectory
    from ff3d.scene import Scene


def _plan(
    scene: Scene, verify: bool, prepared: PreparedPlan | None = None, remedies: bool = False
) -> Trajectory:
    from ff3d.pipeline.plan import plan

    return plan(scene, verify=verify, prepared=prepared, remedies=remedies and verify)


def _reach(scene: Scene) -> tuple[PreparedPlan, ReachReport]:
    """The scene prepared for planning and the reach of its path (ff3d.planning.reach)."""
    from ff3d.planning.planner import prepare
    from ff3d.planning.reach import check_reach

    prep = prepare(scene)
    return prep, check_reach(prep)


def plan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help=SCENE_HELP)
    p.add_argument("--out", metavar="PLAN.json", help="write the plan (docs/plan-format.md)")
    p.add_argument("--csv", metavar="JOINTS.csv", help="write joints, spot, nozzle, Cx per step")
    p.add_argument("--plot", metavar="FIGURE.png", help="write the paper's plots as a PNG")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--no-field", action="store_true", help="plan with the force fields off")
    g.add_argument(
        "--compare",
        action="store_true",
        help="also plan with the fields off: both summaries, overlaid (dashed) in the figure",
    )
    g.add_argument(
        "--compare-modes",
        action="store_true",
        help="plan in the paper's mode, as the scene says and damped: the oscillation, "
        "clearance, forces and joint speeds side by side",
    )
    p.add_argument(
        "--no-verify", action="store_true", help="skip the exact clearance check (verification)"
    )
    p.add_argument(
        "--no-remedies", action="store_true",
        help="keep the scene's own plan even where the exact check finds a collision (by "
        "default the remedies of docs/robots.md are tried until one is safe)",
    )  # fmt: skip
    p.add_argument(
        "--timed", action="store_true",
        help="also run the time law and check the timed path exactly between its samples "
        "(the plan file then holds `timed`: what `ff3d export` writes programs from)",
    )  # fmt: skip
    p.add_argument(
        "--speed-scale", metavar="S", type=speed_scale,
        help="with --timed: scale every limit of the time law (0 < S <= 1; commissioning "
        "runs at 0.1-0.25; default the scene's export.speed_scale)",
    )  # fmt: skip


def speed_scale(text: str) -> float:
    """An argparse type: a speed scale in (0, 1]."""
    try:
        s = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < s <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return s


def _check_timed_options(args: argparse.Namespace) -> None:
    if args.speed_scale is not None and not args.timed:
        raise CLIError("--speed-scale scales the time law: give --timed too")
    if args.timed and (args.no_verify or args.compare_modes):
        other = "--no-verify" if args.no_verify else "--compare-modes"
        raise CLIError(f"--timed and {other} exclude each other (a timed plan is checked exactly)")


def cmd_plan(args: argparse.Namespace) -> int:
    from ff3d.export.tables import summary_table

    _check_timed_options(args)
    scene = read_scene(args.scene)
    if args.no_field:
        scene = scene.replace(planner=dataclasses.replace(scene.planner, fields=False))
    verify = not args.no_verify
    prep, reach = _reach(scene)
    if not reach.ok:  # said before planning: where the plan will stop unless the fields help
        print(_reach_header(scene, reach), file=sys.stderr)
        for message in reach.messages():
            print(f"  {message}", file=sys.stderr)
    if args.compare_modes:
        return _plan_modes(scene, args)
    remedies = not (args.no_remedies or args.no_field)
    traj = (
        _plan_timed(scene, prep, args.speed_scale, remedies=remedies)
        if args.timed
        else _plan(scene, verify, prep, remedies=remedies)
    )
    off = None
    if args.compare:
        off_scene = scene.replace(planner=dataclasses.replace(scene.planner, fields=False))
        off = _plan(off_scene, verify)

    if off is None:
        print(summary_table(traj.summary()))
    else:
        print(summary_table(traj.summary(), compare=off.summary()))
    if args.timed:
        _print_timed(traj)
    return _outputs(args, traj, off)


def _plan_timed(
    scene: Scene, prepared: PreparedPlan, speed_scale: float | None, *, remedies: bool
) -> Trajectory:
    from ff3d.pipeline.timed import plan_timed

    return plan_timed(scene, prepared=prepared, speed_scale=speed_scale, remedies=remedies)


def _print_timed(traj: Trajectory) -> None:
    """The time law's table (cycle time, limited spans, the check between samples), or
    why there is none."""
    from ff3d.export.tables import timed_table
    from ff3d.pipeline.timed import TIMED_KEY

    timed = traj.extra.get(TIMED_KEY)
    if timed is None:
        print("timed: no timed trajectory (the plan has fewer than two steps)", file=sys.stderr)
        return
    print(timed_table(timed.to_dict()))


def _plan_modes(scene: Scene, args: argparse.Namespace) -> int:
    """``--compare-modes``: the scene in the paper's mode, as its file says and damped
    (ff3d.pipeline.modes) side by side; the files are of the scene's own plan, the
    figure with the last mode's dashed."""
    from ff3d.export.tables import modes_table
    from ff3d.pipeline.modes import compare_modes

    plans = compare_modes(scene, verify=not args.no_verify)
    print(modes_table({name: t.summary() for name, t in plans.items()}))
    own = plans.get("scene", plans["paper"])
    other = list(plans.values())[-1]
    return _outputs(args, own, other if other is not own else None)


def _outputs(args: argparse.Namespace, traj: Trajectory, off: Trajectory | None) -> int:
    """Write the plan's files, say what was written and how the plan ended; the exit
    code."""
    from ff3d.export.figure import write_plan_figure
    from ff3d.export.joints_csv import write_joints_csv
    from ff3d.export.plan_file import write_plan_json

    try:
        if args.out:
            write_plan_json(traj, args.out)
        if args.csv:
            write_joints_csv(traj, args.csv)
        if args.plot:
            write_plan_figure(traj, args.plot, compare=off)
    except OSError as e:
        raise written(e) from None

    for what, name in (("plan", args.out), ("joints", args.csv), ("figure", args.plot)):
        if name:
            print(f"wrote {what}: {name}")
    for warning in traj.summary().get("warnings") or ():
        print(f"warning: {warning}", file=sys.stderr)
    timed = traj.extra.get("timed")
    if timed is not None and timed.path_check is not None and not timed.path_check.ok:
        print("warning: the timed path collides or leaves a joint's limits between its samples (see above): `ff3d export` refuses it", file=sys.stderr)  # fmt: skip
    if traj.ik_failure is not None:
        print(f"plan stopped: {traj.ik_failure.message}", file=sys.stderr)
        return EXIT_IK_FAILURE
    return EXIT_OK


def export_scene_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help=SCENE_HELP)
    p.add_argument("out", metavar="OUT.glb")


def cmd_export_scene(args: argparse.Namespace) -> int:
    from ff3d.export.glb import write_scene_glb

    scene = read_scene(args.scene)
    try:
        write_scene_glb(scene, args.out)
    except OSError as e:
        raise written(e, args.out) from None
    print(f"wrote {args.out}: {len(scene.obstacles)} obstacles of scene {scene.name!r}")
    return EXIT_OK


def cmd_scenes(args: argparse.Namespace) -> int:
    for name in list_scenes():
        print(name)
    return EXIT_OK


def scene_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help=SCENE_HELP)


def cmd_check(args: argparse.Namespace) -> int:
    """Validate the file, then build what planning needs (meshes, clouds, path, step count;
    each cloud's report is printed) and check that the arm reaches every step of the path
    (exit 1 where it does not)."""
    scene = read_scene(args.scene)
    prep, reach = _reach(scene)
    for warning in prep.robot.warnings:
        print(f"warning: {warning}")
    n = prep.path.n_steps(scene.planner.speed_mps, scene.planner.dt_s)
    print(
        f"OK: {scene.name}: {len(scene.obstacles)} obstacles, {len(scene.fields)} protected links,"
        f" path {prep.path.length_m:.3f} m on {scene.path.surface if scene.path else '-'}"
        f" ({n} steps of {scene.planner.dt_s:g} s)"
    )
    for line in cloud_lines(prep):
        print(line)
    if reach.ok:
        print(
            f"reach: every waypoint and every step in reach ({len(reach.s)} poses in"
            f" {reach.compute_time_s * 1e3:.1f} ms)"
        )
        return EXIT_OK
    print(_reach_header(scene, reach))
    for message in reach.messages():
        print(f"  {message}")
    return EXIT_IK_FAILURE


def cloud_lines(prep: PreparedPlan) -> list[str]:
    """What loading each cloud obstacle found (docs/scans.md): points read, kept after the
    crop and the voxels, the box (in the scan's frame), the spacing and noise the margin is
    made of (the scene's, else the estimates) and the margin; a work surface's fit."""
    out = []
    for o, c in zip(prep.scene.obstacles, prep.geometry.clouds):
        if c is None:
            continue
        r = c.cloud.report
        lo = ", ".join(f"{x:.3f}" for x in r.bbox_min)
        hi = ", ".join(f"{x:.3f}" for x in r.bbox_max)
        voxel = "" if r.voxel_m is None else f" (voxels {r.voxel_m * 1e3:g} mm)"
        out.append(
            f"cloud {o.name} ({r.file}, {r.format}): {r.points_read:,} points read, "
            f"{r.points_cropped:,} in the crop, {r.points_kept:,} kept{voxel}; "
            f"box [{lo}] .. [{hi}] m; spacing {r.spacing_m * 1e3:.1f} mm (estimate "
            f"{r.spacing_estimate_m * 1e3:.1f}), noise {r.noise_m * 1e3:.1f} mm (estimate "
            f"{r.noise_estimate_m * 1e3:.1f}), margin {r.margin_m * 1e3:.1f} mm; "
            f"read in {r.load_s:.2f} s"
        )
        if c.surface is not None:
            out.append(
                f"  work surface: a {c.surface.kind} fitted within {c.surface.rms_m * 1e3:.1f} mm "
                f"RMS ({len(c.surface.mesh.faces)} triangles)"
            )
    return out


def _reach_header(scene: Scene, reach: ReachReport) -> str:
    return (
        f"warning: the arm does not reach {len(reach.issues)} part(s) of the path with the"
        f" stream at its planned orientation and {scene.stream.length_m:g} m long"
        f" ({len(reach.s)} poses checked in {reach.compute_time_s * 1e3:.1f} ms):"
    )


COMMANDS = (
    Command(
        name="plan", help="plan a scene's path; print the summary", arguments=plan_arguments,
        run=cmd_plan, one_shot=True, kernels=True,
    ),
    Command(
        name="export-scene", help="write the scene's obstacles as one GLB",
        arguments=export_scene_arguments, run=cmd_export_scene, one_shot=True,
    ),
    Command(
        name="scenes", help="list the scenes in scenes/", arguments=lambda p: None,
        run=cmd_scenes, one_shot=True,
    ),
    Command(
        name="check", help="validate a scene file (and that its path can be planned)",
        arguments=scene_argument, run=cmd_check, one_shot=True, kernels=True,
    ),
)  # fmt: skip
