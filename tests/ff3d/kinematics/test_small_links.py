"""The fields derived for the elbow, the wrist, the flange and the tool (ff3d.kinematics.arm):
D_min holds the link's whole collision geometry, no smaller ellipsoid of its kind does,
the shell reaches 50 mm past D_min across the link; on every shipped robot, the zoo's
and the offset-wrist fixture."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ff3d.data import robot_urdf
from ff3d.kinematics.arm import (
    SMALL_LINK_SHELL_M,
    TOOL_RADIUS_M,
    enclosing_foci,
    fit_small_link,
    protected_links,
    shape_points,
    shell_er,
)
from ff3d.kinematics.robot import Robot, load_robot
from ff3d.planning.field import cx_of_points

DATA = Path(__file__).resolve().parents[2] / "data"
ZOO = DATA / "zoo"


def _robots() -> list:
    """The shipped arms and the fixture (fast), the zoo's (slow: real meshes)."""
    out = [pytest.param(n, robot_urdf(n), id=n) for n in ("denso_vs6556", "abb_irb4600_60_205", "kuka_kr6r700sixx", "ur10e")]  # fmt: skip
    fixture = DATA / "robots" / "abb_irb4600_j6_offset_20mm" / "abb_irb4600_j6_offset_20mm.urdf"
    out.append(pytest.param("j6_offset_20mm", fixture, id="j6_offset_20mm"))
    for name in json.loads((ZOO / "zoo.json").read_text()):
        urdf = ZOO / name / "urdf" / f"{name}.urdf"
        out.append(pytest.param(name, urdf, id=f"zoo-{name}", marks=pytest.mark.slow))
    return out


ROBOTS = _robots()


def _link_points(robot: Robot, link: str) -> np.ndarray:
    """Every collision point of ``link`` and the fixed links after it, in its frame."""
    i = robot.link_index(link)
    Ts = robot.with_base_pose(np.eye(4)).fk(np.zeros(6))
    T_inv = np.linalg.inv(Ts[i])
    group = [i]
    for j in range(i + 1, robot.n_links):
        if robot.joint_of_link[j] >= 0:
            break
        group.append(j)
    pts = []
    for s in robot.collision:
        if s.link in group:
            p = shape_points(s) @ Ts[s.link, :3, :3].T + Ts[s.link, :3, 3]
            pts.append(p @ T_inv[:3, :3].T + T_inv[:3, 3])
    return np.vstack(pts)


@pytest.mark.parametrize(("name", "urdf"), ROBOTS)
def test_d_min_holds_each_small_links_geometry(name: str, urdf: Path) -> None:
    robot = load_robot(urdf)
    derived = {d.name: d for d in protected_links(robot, T_flange_nozzle=np.eye(4)).links}
    assert {"wrist", "flange"} <= set(derived), name
    for key in ("elbow", "wrist", "flange"):
        if key not in derived:
            continue
        d = derived[key]
        cx = cx_of_points(_link_points(robot, d.link), d.p1, d.p2)
        assert d.kp is not None and d.er is not None
        assert cx.max() <= d.kp + 1e-9, (name, key, cx.max(), d.kp)
        assert cx.max() > d.kp - 0.05, (name, key)  # and not much bigger than it
        c = 0.5 * math.dist(d.p1, d.p2)
        # the shell: D_max's semi-minor axis is D_min's plus 50 mm
        b_min, b_max = c * math.sqrt(d.kp**2 - 1), c * math.sqrt((d.kp + d.er) ** 2 - 1)
        assert b_max - b_min == pytest.approx(SMALL_LINK_SHELL_M, abs=1e-9)


@pytest.mark.slow
def test_enclosing_foci_is_the_smallest_on_its_axis(rng: np.random.Generator) -> None:
    for _ in range(50):
        pts = rng.normal(size=(200, 3)) * rng.uniform(0.01, 0.3, size=3)
        axes = np.eye(3)
        P1, P2, c = enclosing_foci(pts, axes, 1.3)
        assert cx_of_points(pts, P1, P2).max() == pytest.approx(1.3, abs=1e-9)
        # the same axis and centre, 1 % closer foci: some point leaves D_min
        m, u = 0.5 * (P1 + P2), (P1 - P2) / np.linalg.norm(P1 - P2)
        assert cx_of_points(pts, m + 0.99 * c * u, m - 0.99 * c * u).max() > 1.3
        _, _, c_fit, kp = fit_small_link(pts, axes)
        assert kp * (kp**2 - 1) * c_fit**3 <= 1.3 * (1.3**2 - 1) * c**3 + 1e-15


def test_shell_er_closed_form() -> None:
    for c, kp in ((0.05, 1.1), (0.2, 1.55), (0.03, 3.0)):
        er = shell_er(c, kp, 0.05)
        assert c * math.sqrt((kp + er) ** 2 - 1) - c * math.sqrt(kp**2 - 1) == pytest.approx(0.05)


def test_the_tool_field_holds_the_guns_capsule() -> None:
    robot = load_robot(robot_urdf("abb_irb4600_60_205"))
    T = np.eye(4)
    T[:3, :3] = [[math.cos(0.8), 0, math.sin(0.8)], [0, 1, 0], [-math.sin(0.8), 0, math.cos(0.8)]]
    T[:3, 3] = [0.03, 0.0, 0.15]
    tool = {d.name: d for d in protected_links(robot, T_flange_nozzle=T).links}["tool"]
    assert tool.link == robot.link_names[-1] and tool.transfer == "direct"
    # the capsule: points on the segment flange -> nozzle and around it at the radius
    t = T[:3, 3]
    u = t / np.linalg.norm(t)
    v = np.cross(u, [0.0, 1.0, 0.0])
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    s = np.linspace(0, 1, 41)[:, None]
    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = TOOL_RADIUS_M * (np.cos(a)[:, None] * v + np.sin(a)[:, None] * w)
    body = (s * t)[:, None, :] + ring[None, :, :]
    caps = np.vstack([-TOOL_RADIUS_M * u, t + TOOL_RADIUS_M * u])
    cx = cx_of_points(np.vstack([body.reshape(-1, 3), caps]), tool.p1, tool.p2)
    assert tool.kp is not None and cx.max() <= tool.kp + 1e-9
    # no tool offset: no tool field
    assert "tool" not in {d.name for d in protected_links(robot, T_flange_nozzle=np.eye(4)).links}
