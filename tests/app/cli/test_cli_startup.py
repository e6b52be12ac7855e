"""What the ``ff3d`` command does to its own process to start and end sooner: the garbage
collector's settings for the commands that run once (app.main.ONE_SHOT_COMMANDS), and
the modules a waypoint plan leaves unloaded. Each case is a fresh interpreter."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.main import ONE_SHOT_COMMANDS, ONE_SHOT_GC_THRESHOLD


def _probe(argv_expr: str, command: list[str]) -> list[str]:
    """Run ``app.main.main`` in a fresh interpreter with ``sys.argv`` set to ``ff3d
    COMMAND``; its stdout's last line holds the collector's youngest threshold, whether
    objects were frozen, and which of coat/coverage modules were loaded."""
    code = (
        "import gc, io, contextlib, sys\n"
        f"sys.argv = ['ff3d', *{command!r}]\n"
        "from app.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main({argv_expr})\n"
        "loaded = [m for m in ('ff3d.coverage.coat', 'ff3d.coverage.patches') if m in sys.modules]\n"
        "print(rc, gc.get_threshold()[0], gc.get_freeze_count() > 0, ','.join(loaded) or '-')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1].split()


@pytest.mark.slow
def test_a_one_shot_command_from_its_command_line_collects_less_and_freezes_at_the_end() -> None:
    assert "plan" in ONE_SHOT_COMMANDS and "app" not in ONE_SHOT_COMMANDS
    rc, threshold, frozen, loaded = _probe("", ["plan", "case2_wall", "--no-verify"])
    assert (rc, int(threshold), frozen) == ("0", ONE_SHOT_GC_THRESHOLD, "True")
    # a waypoint path loads neither the coverage raster nor the coat model
    assert loaded == "-"


def test_main_called_with_arguments_leaves_the_process_as_it_was() -> None:
    rc, threshold, frozen, _ = _probe("['scenes']", ["scenes"])
    assert rc == "0"
    assert int(threshold) != ONE_SHOT_GC_THRESHOLD and frozen == "False"


@pytest.mark.slow
def test_a_server_command_keeps_the_defaults() -> None:
    # a token too short to be used: the command runs, and stops before its server starts
    rc, threshold, frozen, _ = _probe("", ["app", "--token", "short"])
    assert rc == "2"
    assert int(threshold) != ONE_SHOT_GC_THRESHOLD and frozen == "False"


#: What a plan of boxes and cylinders leaves unimported (issue 24: a warm plan's start):
#: trimesh (with networkx and scipy's sparse matrices), scipy's KD-trees and hulls, FCL
#: (only where the exact check meets a contact) and yourdfpy (only where the URDF is one
#: ff3d.kinematics.urdf_tree cannot read).
NOT_FOR_PRIMITIVES = ("trimesh", "networkx", "scipy.sparse", "scipy.spatial", "fcl", "yourdfpy")


@pytest.mark.slow
def test_a_plan_of_primitives_imports_no_mesh_library(tmp_path: Path) -> None:
    plan = tmp_path / "case1.json"
    code = (
        "import io, contextlib, json, sys\n"
        f"sys.argv = ['ff3d', 'plan', 'case1_ceiling', '--out', {str(plan)!r}]\n"
        "from app.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    rc = main()\n"
        f"heavy = {NOT_FOR_PRIMITIVES!r}\n"
        "print(rc, ','.join(m for m in heavy if m in sys.modules) or '-')\n"
        "# the probe sees them where they are used: the scene's trimesh meshes\n"
        "from ff3d.data import scene_file\nfrom ff3d.scene import SceneGeometry, load_scene\n"
        "SceneGeometry(load_scene(scene_file('case1_ceiling'))).meshes\n"
        "print(','.join(m for m in heavy if m in sys.modules) or '-')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    (rc, during), after = (line.split() for line in out.stdout.strip().splitlines()[-2:])
    assert rc == "0"
    assert during == "-", f"a plan of primitives imported {during}"
    assert {"trimesh", "networkx", "scipy.sparse"} <= set(after[0].split(","))
    summary = json.loads(plan.read_text())["summary"]
    assert summary["collisions"] == [] and summary["min_clearance_m"] > 0
