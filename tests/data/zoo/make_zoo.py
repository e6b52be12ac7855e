"""Build the robot zoo (tests/data/zoo/) from the public ROS description packages.

Each robot is one package folder here: ``<package>/urdf/<robot>.urdf`` (the package's
xacro expanded with the ``xacro`` package, every ``$(find PKG)`` pointed at the package's
own files), its collision meshes at the paths the URDF names (``package://...``), the
repository's LICENSE file (or, where the repository has none, the package's
``package.xml``, whose ``<license>`` tag is its licence). The visual meshes are left out
(the URDF still names them: ff3d plans with the collision geometry, draws it and says so).
A collision mesh of more than :data:`MAX_FACES` triangles is decimated to that many.

Run (with the repositories' git folders on this machine)::

    python tests/data/zoo/make_zoo.py MIRRORS_FOLDER [ROBOT...]

where ``MIRRORS_FOLDER/<owner>+<name>/repo`` is each repository's git folder. It writes
``tests/data/zoo/<robot>/...`` and ``tests/data/zoo/zoo.json`` (what came from where).
``python tests/data/zoo/make_zoo.py scenes [ROBOT...]`` then writes each robot's two
scenes (:func:`scene_docs`). It needs the ``zoo`` extra (``pip install -e '.[zoo]'``:
xacro, and fast-simplification for trimesh's decimation).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Collision meshes above this many triangles are decimated.
MAX_FACES = 2000


@dataclass(frozen=True)
class Source:
    """One robot: its name here, the repository (``owner/name``), the package, the
    top-level xacro or URDF in it and the packages its xacro includes."""

    name: str
    repo: str
    package: str
    description: str
    includes: tuple[str, ...] = ()


ZOO = (
    Source("abb_irb2400", "ros-industrial/abb", "abb_irb2400_support", "urdf/irb2400.xacro", ("abb_resources",)),
    Source("kuka_kr16_2", "ros-industrial/kuka_experimental", "kuka_kr16_support", "urdf/kr16_2.xacro", ("kuka_resources",)),
    Source("kuka_kr210l150", "ros-industrial/kuka_experimental", "kuka_kr210_support", "urdf/kr210l150.xacro", ("kuka_resources",)),
    Source("kuka_kr10r1420", "ros-industrial/kuka_experimental", "kuka_kr10_support", "urdf/kr10r1420.xacro", ("kuka_resources",)),
    Source("fanuc_m10ia", "ros-industrial/fanuc", "fanuc_m10ia_support", "urdf/m10ia.xacro", ("fanuc_resources",)),
    Source("fanuc_r1000ia80f", "ros-industrial/fanuc", "fanuc_r1000ia_support", "urdf/r1000ia80f.xacro", ("fanuc_resources",)),
    Source("motoman_gp25", "ros-industrial/motoman", "motoman_gp25_support", "urdf/gp25.xacro", ("motoman_resources",)),
    Source("motoman_mh12", "ros-industrial/motoman", "motoman_mh12_support", "urdf/mh12.xacro", ("motoman_resources",)),
    Source("staubli_rx160", "ros-industrial/staubli", "staubli_rx160_support", "urdf/rx160.xacro", ("staubli_resources",)),
    Source("ur10e", "ros-industrial/universal_robot", "ur_description", "urdf/ur10e.xacro"),
    Source("ur5e", "ros-industrial/universal_robot", "ur_description", "urdf/ur5e.xacro"),
    Source("fanuc_lrmate200id", "ros-industrial/fanuc", "fanuc_lrmate200id_support", "urdf/lrmate200id.xacro", ("fanuc_resources",)),
    Source("ur3e", "ros-industrial/universal_robot", "ur_description", "urdf/ur3e.xacro"),
)  # fmt: skip


def _git(git_dir: Path, *args: str) -> bytes:
    return subprocess.run(["git", "--git-dir", str(git_dir), *args], check=True, capture_output=True).stdout  # fmt: skip


def _extract(git_dir: Path, packages: tuple[str, ...], into: Path) -> None:
    """The packages' text files and collision meshes (the visual meshes stay behind)."""
    listing = _git(git_dir, "ls-tree", "-r", "--name-only", "HEAD", *packages).decode().split("\n")
    for name in filter(None, listing):
        is_mesh = "/meshes/" in name
        if is_mesh and "/collision/" not in name:
            continue
        if not is_mesh and not name.endswith((".xacro", ".urdf", ".yaml", ".xml")):
            continue
        try:
            data = _git(git_dir, "show", f"HEAD:{name}")
        except subprocess.CalledProcessError:  # a large file the copy does not hold
            continue
        (into / name).parent.mkdir(parents=True, exist_ok=True)
        (into / name).write_bytes(data)


def _expand(src: Source, root: Path) -> str:
    """The package's xacro expanded, ``$(find PKG)`` pointing into ``root``."""
    import xacro
    from xacro import substitution_args

    substitution_args._eval_find = lambda pkg: str(root / pkg)  # no ROS install here
    doc = xacro.process_file(str(root / src.package / src.description))
    return str(doc.toprettyxml(indent="  "))


def _collision_uris(urdf: str) -> list[str]:
    from lxml import etree

    root = etree.fromstring(urdf.encode())
    return sorted({m.get("filename") for m in root.iter("mesh") if m.getparent().getparent().tag == "collision"})  # fmt: skip


def _copy_mesh(source: Path, target: Path) -> dict:
    import trimesh

    target.parent.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.load(str(source), force="mesh")
    faces = len(mesh.faces)
    if faces > MAX_FACES:  # quadric decimation (fast-simplification, trimesh's own)
        mesh = mesh.simplify_quadric_decimation(face_count=MAX_FACES)
        target.write_bytes(mesh.export(file_type=target.suffix.lstrip(".").lower()))
    else:
        target.write_bytes(source.read_bytes())
    return {"faces": faces, "kept_faces": len(mesh.faces)}


def build(mirrors: Path, names: tuple[str, ...] = ()) -> None:
    """Every robot of :data:`ZOO` (or those named) from its repository's git folder."""
    zoo_json = HERE / "zoo.json"
    record = json.loads(zoo_json.read_text()) if names and zoo_json.exists() else {}
    for src in ZOO:
        if names and src.name not in names:
            continue
        git_dir = mirrors / src.repo.replace("/", "+") / "repo"
        commit = _git(git_dir, "rev-parse", "HEAD").decode().strip()
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            _extract(git_dir, (src.package, *src.includes), root)
            urdf = _expand(src, root)
            out = HERE / src.name
            (out / "urdf").mkdir(parents=True, exist_ok=True)
            (out / "urdf" / f"{src.name}.urdf").write_text(urdf)
            meshes = {}
            for uri in _collision_uris(urdf):
                rest = uri.removeprefix(f"package://{src.package}/")
                meshes[rest] = _copy_mesh(root / src.package / rest, out / rest)
            try:
                (out / "LICENSE").write_bytes(_git(git_dir, "show", "HEAD:LICENSE"))
                licence_file = "LICENSE"
            except subprocess.CalledProcessError:
                (out / "package.xml").write_bytes((root / src.package / "package.xml").read_bytes())
                licence_file = "package.xml"
            record[src.name] = {
                "repo": src.repo, "commit": commit, "package": src.package,
                "source": f"{src.package}/{src.description}", "licence_file": licence_file,
                "meshes": meshes,
            }  # fmt: skip
            print(f"{src.name}: {len(meshes)} collision meshes from {src.repo}@{commit[:10]}")
    zoo_json.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


# ---------------------------------------------------------------------------------------
# the scenes: a wall serpentine and a ceiling raster in each robot's reach

#: Steps each path is planned in (its speed chosen for it, dt 0.1 s).
STEPS = 600


def _arm_size(urdf: Path) -> tuple[float, float]:
    """``(reach m, shoulder height m)``: the flange's farthest distance from J1's axis
    and J2's height at the zero pose."""
    from ff3d.kinematics.arm import reach_m
    from ff3d.kinematics.opw import zero_pose_axes
    from ff3d.kinematics.robot import load_robot

    robot = load_robot(urdf)
    return reach_m(robot), float(zero_pose_axes(robot).o[1][2])


def _speed(points: list[list[float]]) -> float:
    import numpy as np

    p = np.asarray(points)
    return round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) / (STEPS * 0.1), 4)


def _wall(name: str, robot: dict, R: float, h: float, stream: float, f: float) -> dict:
    """A wall facing the robot, the flange ``f`` R from J1's axis at the middle stroke:
    three horizontal strokes 0.5 R long, 0.15 R apart, around the shoulder's height,
    under a ledge (its underside 0.075 R above the top stroke) that sticks out past the
    nozzle."""
    x = round(f * R + stream + 0.1, 3)
    ledge = round(stream + 0.15, 3)  # out past the nozzle: the wrist passes under it
    strokes = [[x, y * R, h + dz * R] for dz, ys in ((0.15, (-0.25, 0.25)), (0.0, (0.25, -0.25)), (-0.15, (-0.25, 0.25))) for y in ys]  # fmt: skip
    return {
        "name": f"{name}_wall",
        "description": f"The zoo: {name} paints a wall {x:.2f} m in front of it (reach R {R:.2f} m).",
        "robot": robot,
        "stream": {"length_m": stream},
        "planner": {"speed_mps": _speed(strokes), "dt_s": 0.1},
        "obstacles": [{"name": "wall", "box": {"size": [0.2, 4 * R, 4 * R]},
                       "pose": {"xyz": [x + 0.1, 0.0, h]}, "work_surface": True},
                      {"name": "ledge", "box": {"size": [ledge, 4 * R, 0.05 * R]},
                       "pose": {"xyz": [x - ledge / 2, 0.0, h + 0.25 * R]}}],
        "path": {"surface": "wall", "waypoints": [[round(v, 4) for v in p] for p in strokes]},
    }  # fmt: skip


def _ceiling(name: str, robot: dict, R: float, h: float, stream: float, f: float) -> dict:
    """A ceiling above the robot, the flange ``f`` R above the shoulder: six passes along
    y over 0.25 R by 0.4 R of it, 0.3 R to 0.55 R in front, beside a duct under the
    ceiling (0.04 R in radius, 0.1 R beyond the region's far edge)."""
    z = round(h + f * R + stream + 0.1, 3)
    x0, x1, y0 = 0.3 * R, 0.55 * R, 0.2 * R
    region = [[x0, -y0, z], [x1, -y0, z], [x1, y0, z], [x0, y0, z]]
    passes = 0.4 * R * 6 + (x1 - x0)
    return {
        "name": f"{name}_ceiling",
        "description": f"The zoo: {name} paints a ceiling {z:.2f} m high (reach R {R:.2f} m).",
        "robot": robot,
        "stream": {"length_m": stream},
        "planner": {"speed_mps": round(passes / (STEPS * 0.1), 4), "dt_s": 0.1},
        "obstacles": [{"name": "ceiling", "box": {"size": [4 * R, 4 * R, 0.2]},
                       "pose": {"xyz": [0.0, 0.0, z + 0.1]}, "work_surface": True},
                      {"name": "duct", "cylinder": {"radius": round(0.04 * R, 3), "length": 4 * R},
                       "pose": {"xyz": [round(x1 + 0.1 * R, 3), 0.0, round(z - 0.06 * R, 3)],
                                "rpy": [1.5707963267948966, 0, 0]}}],
        "path": {"surface": "ceiling", "coverage": {
            "region": [[round(v, 4) for v in p] for p in region], "direction": [0, 1, 0],
            "spacing_m": round((x1 - x0) / 5, 3), "overspray_m": 0.0}},
    }  # fmt: skip


#: The flange's distance (a fraction of the reach R) tried for each job, in order: the
#: first where one IK branch follows the whole path is kept (:func:`_one_branch`).
WALL_FRACTIONS = (0.65, 0.7, 0.6, 0.75, 0.55, 0.5)
CEILING_FRACTIONS = (0.45, 0.4, 0.5, 0.35, 0.55, 0.3)


def _one_branch(scene) -> bool:
    """Whether the arm reaches the whole path (:func:`ff3d.planning.reach.check_reach`)
    and one IK branch follows it: the path planned with the fields off (the stream at its
    planned orientation) completes with no joint beyond its limits or its speed. A path
    the arm can only follow by flipping its elbow or wrist half-way (at a joint limit)
    has no continuous plan there, whatever the fields do; the job is placed elsewhere."""
    import dataclasses

    from ff3d.pipeline.plan import plan
    from ff3d.planning.planner import prepare
    from ff3d.planning.reach import check_reach

    if not check_reach(prepare(scene)).ok:
        return False
    bare = scene.replace(planner=dataclasses.replace(scene.planner, fields=False))
    traj = plan(bare, verify=True)
    v = traj.verification
    return traj.completed and not (v.joint_limit_violations or v.joint_speed_violations)


def scene_docs(name: str) -> dict[str, dict]:
    """The robot's two scenes (file name -> document), sized on its reach R and its
    shoulder height h, each placed where one IK branch follows its whole path
    (:func:`_one_branch`): a wall serpentine and a ceiling raster. The stream is 0.2 R long (at most 0.30 m), the gun
    straight, 0.1 m long."""
    from ff3d.scene import scene_from_dict

    urdf = f"{name}/urdf/{name}.urdf"
    R, h = _arm_size(HERE / urdf)
    stream = round(min(0.30, 0.2 * R), 3)
    robot = {"urdf": urdf, "tool": {"xyz": [0.0, 0.0, 0.1], "rpy": [0, 0, 0]}}
    out = {}
    for job, make, fractions in (
        ("wall", _wall, WALL_FRACTIONS),
        ("ceiling", _ceiling, CEILING_FRACTIONS),
    ):
        for f in fractions:
            doc = make(name, robot, R, h, stream, f)
            if _one_branch(scene_from_dict(doc, source=name, base_dir=HERE)):
                break
        else:
            raise SystemExit(
                f"{name}: no {job} placement of {fractions} that one IK branch follows"
            )
        out[f"{name}_{job}.yaml"] = doc
    return out


def write_scenes(names: tuple[str, ...] = ()) -> None:
    """Every robot's two scenes (or those of the robots named)."""
    import yaml

    for src in ZOO:
        if names and src.name not in names:
            continue
        for file, doc in scene_docs(src.name).items():
            (HERE / file).write_text(
                yaml.safe_dump(
                    {"format": "ff3d-scene/2", **doc}, sort_keys=False, default_flow_style=None
                )
            )
            print(f"wrote {file}")


if __name__ == "__main__" and sys.argv[1:2] == ["scenes"]:
    write_scenes(tuple(sys.argv[2:]))
elif __name__ == "__main__":
    build(Path(sys.argv[1]), tuple(sys.argv[2:]))
