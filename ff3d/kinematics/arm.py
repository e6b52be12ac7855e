"""What ff3d derives from an arm's chain and collision geometry, for any 6-revolute URDF:
its protected links (the paper's three kinds), the configuration a plan starts from, its
reach, and the report ``ff3d robot`` prints.

Protected links (the paper's section 4, generalised; docs/method-decisions.md):

- **upper arm**: on the link J2 moves (J2's child), from the elbow (on J3's axis, P1) to
  the shoulder (on J2's axis, P2); the force's part along it is dropped (perpendicular
  transfer). The foci are the feet of the two axes' common perpendicular; for parallel
  axes (the usual case) the one through the middle of the link's collision geometry.
- **forearm**: for a roll wrist (J4 along the forearm, OPW arms) on J4's axis, from the
  foot of J3's and J4's common perpendicular (P2, the elbow end) to past the wrist centre
  (J4's point nearest J5's axis) by as much as it takes for D_min (Cx = Kp) to contain the
  wrist housing (the collision geometry J5 moves, at every J5 angle), as the Denso
  decision does by hand; for a UR-style arm (J4 parallel to J3) on J3's child, from J3's
  axis to J4's axis past which it is stretched the same way over J4's housing.
- **elbow** (for a roll wrist: the housing J3 moves, where J4's motor sits), **wrist** and
  **flange**: the links J3, J5 and J6 move (each with the fixed links after it),
  and **tool**: the spray gun, a capsule from the flange to the nozzle (the exact check's
  body): each an ellipsoid whose D_min (Cx = Kp) is the smallest one, about the centre of
  the link's collision geometry along the best of its principal axes and its joint's axis,
  that contains all of it (:func:`enclosing_foci`); its shell is
  :data:`SMALL_LINK_SHELL_M` thick across the link (:func:`shell_er`).
- **stream**: the stream link itself (the paper's values).

The start configuration, when a scene gives no ``robot.home``: the IK solution at the
path's first pose with the most margin to the joint limits (each joint's margin as a
fraction of half its range; the smallest counts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.ik import IKSolver
from ff3d.kinematics.opw import line_feet, zero_pose_axes
from ff3d.kinematics.robot import CollisionShape, Robot, mesh_vertices

#: Two joint axes this close to parallel (sin of their angle) count as parallel.
PARALLEL_SIN = 1e-6
#: D_min's Kp the forearm's extension is sized for (the paper's arm-link value).
ARM_KP = 1.1
#: J5 (or J4) angles sampled over its range when sizing the forearm's extension.
SWEEP_SAMPLES = 49
#: The extension is sized in steps of this (m).
EXTENSION_STEP_M = 1e-3
#: How far D_max reaches beyond D_min across the wrist, the flange and the tool (m): the
#: arm links' Er (0.15) would give these short ellipsoids a shell of a few centimetres.
SMALL_LINK_SHELL_M = 0.05
#: Radius of the spray gun's capsule from the flange to the nozzle (m): the exact check's
#: tool body and the tool's field.
TOOL_RADIUS_M = 0.015
#: A tool offset shorter than this is folded into the flange: no tool body, no field (m).
TOOL_MIN_LENGTH_M = 1e-3


@dataclass(frozen=True)
class ProtectedLink:
    """A protected link's geometry: foci ``p1``, ``p2`` in ``link``'s frame (m), the
    transfer rule, and how they were found (``note``)."""

    name: str
    link: str
    p1: tuple[float, float, float]
    p2: tuple[float, float, float]
    transfer: str
    note: str
    er: float | None = None  # its own Er and Kp (the wrist, flange, tool), else the arm links'
    kp: float | None = None


@dataclass(frozen=True)
class DerivedLinks:
    """The derived protected links and what could not be derived well (``warnings``)."""

    links: tuple[ProtectedLink, ...]
    warnings: tuple[str, ...] = ()


def _child_of_joint(robot: Robot, j: int) -> int:
    """The chain link joint ``j`` moves directly (its child)."""
    return int(np.flatnonzero(robot.joint_of_link == j)[0])


def _links_moved_by(robot: Robot, j: int) -> list[int]:
    """Joint ``j``'s child and the fixed links after it, up to the next joint."""
    first = _child_of_joint(robot, j)
    out = [first]
    for i in range(first + 1, robot.n_links):
        if robot.joint_of_link[i] >= 0:
            break
        out.append(i)
    return out


def shape_points(shape: CollisionShape) -> FloatArray:
    """Points ``(N, 3)`` in the shape's link frame whose convex hull is (or, for curved
    shapes, closely samples) the shape: box corners, cylinder rims, sphere points, mesh
    vertices."""
    kind, size = shape.kind, shape.size
    if kind == "box":
        h = np.asarray(size) / 2
        local = np.array(np.meshgrid(*[[-v, v] for v in h])).reshape(3, -1).T
    elif kind == "cylinder":
        r, length = size
        a = np.linspace(0, 2 * math.pi, 24, endpoint=False)
        ring = np.c_[r * np.cos(a), r * np.sin(a)]
        local = np.vstack([np.c_[ring, np.full(24, z)] for z in (-length / 2, length / 2)])
    elif kind == "sphere":
        d = np.vstack(
            [np.eye(3), -np.eye(3), np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T]
        )
        local = size[0] * d / np.linalg.norm(d, axis=1, keepdims=True)
    else:
        assert shape.mesh_path is not None
        local = mesh_vertices(shape.mesh_path, tuple(size))
    return local @ shape.T_link_shape[:3, :3].T + shape.T_link_shape[:3, 3]


def _geometry_points(robot: Robot, links: list[int]) -> list[tuple[int, FloatArray]]:
    return [(s.link, shape_points(s)) for s in robot.collision if s.link in links]


def _world_points(Ts: FloatArray, parts: list[tuple[int, FloatArray]]) -> FloatArray:
    if not parts:
        return np.zeros((0, 3))
    return np.vstack([pts @ Ts[i, :3, :3].T + Ts[i, :3, 3] for i, pts in parts])


def _in_link(Ts: FloatArray, link: int, p: FloatArray) -> tuple[float, float, float]:
    T = Ts[link]
    local = T[:3, :3].T @ (p - T[:3, 3])
    return (float(local[0]), float(local[1]), float(local[2]))


def _feet_at(o1, a1, o2, a2, centre) -> tuple[FloatArray, FloatArray]:
    """The feet of two axes' common perpendicular; for parallel axes the one through
    ``centre``'s foot on the first (or through the first axis' point without one)."""
    if float(np.linalg.norm(np.cross(a1, a2))) > PARALLEL_SIN:
        f1, f2, _, _ = line_feet(o1, a1, o2, a2)
        return f1, f2
    c = o1 if centre is None else centre
    f1 = o1 + float((c - o1) @ a1) * a1
    return f1, o2 + float((f1 - o2) @ a2) * a2


def _max_cx(points: FloatArray, P1: FloatArray, P2: FloatArray) -> float:
    L = float(np.linalg.norm(P1 - P2))
    s = np.linalg.norm(points - P1, axis=1) + np.linalg.norm(points - P2, axis=1)
    return float(s.max() / L)


def _extension(P2, W, housing: FloatArray, kp: float) -> tuple[float, float]:
    """How far past ``W`` (away from ``P2``) P1 must go for the ellipsoid Cx = ``kp``
    on (P1, P2) to contain every ``housing`` point, in steps of 1 mm up to the forearm's
    own length; ``(extension m, the largest Cx of the housing there)``."""
    u = (W - P2) / np.linalg.norm(W - P2)
    e_max = float(np.linalg.norm(W - P2))
    e = 0.0
    cx = _max_cx(housing, W, P2)
    while cx > kp and e < e_max:
        e = min(e_max, e + EXTENSION_STEP_M)
        cx = _max_cx(housing, W + e * u, P2)
    return e, cx


def _sweep(robot: Robot, joints: tuple[int, ...], links: list[int]) -> FloatArray:
    """The collision geometry of ``links`` in the root frame, with ``joints`` swept over
    their ranges (within one turn; a grid) and every other joint at zero."""
    parts = _geometry_points(robot, links)
    if not parts:
        return np.zeros((0, 3))
    n = SWEEP_SAMPLES if len(joints) == 1 else 13
    grids = [
        np.linspace(max(robot.lower[j], -math.pi), min(robot.upper[j], math.pi), n) for j in joints
    ]
    Q = np.zeros((n ** len(joints), robot.n_joints))
    for j, g in zip(joints, np.meshgrid(*grids, indexing="ij")):
        Q[:, j] = g.ravel()
    Ts = robot.with_base_pose(np.eye(4)).fk(Q)
    return np.vstack([_world_points(T, parts) for T in Ts])


def _upper_arm(robot: Robot, Ts: FloatArray, o, a) -> ProtectedLink:
    link = _child_of_joint(robot, 1)
    parts = _geometry_points(robot, _links_moved_by(robot, 1))
    pts = _world_points(Ts, parts)
    centre = pts.mean(axis=0) if len(pts) else line_feet(o[0], a[0], o[1], a[1])[1]
    P2, P1 = _feet_at(o[1], a[1], o[2], a[2], centre)
    return ProtectedLink(
        name="upper_arm",
        link=robot.link_names[link],
        p1=_in_link(Ts, link, P1),
        p2=_in_link(Ts, link, P2),
        transfer="perpendicular",
        note="elbow (J3's axis) -> shoulder (J2's axis)",
    )


def _forearm(robot: Robot, Ts: FloatArray, o, a, kp: float) -> tuple[ProtectedLink, list[str]]:
    roll = float(np.linalg.norm(np.cross(a[2], a[3]))) > PARALLEL_SIN
    if roll:  # on J4's axis, from the foot of J3's and J4's common perpendicular
        link, sweep, housing_links = _child_of_joint(robot, 3), (4,), _links_moved_by(robot, 4)
        _, P2, _, _ = line_feet(o[2], a[2], o[3], a[3])
        what = "J4's axis from the elbow to past the wrist centre"
    else:  # UR-style: from J3's axis (where the forearm's geometry is) to the wrist
        link, sweep = _child_of_joint(robot, 2), (3, 4)
        housing_links = _links_moved_by(robot, 3) + _links_moved_by(robot, 4)
        pts = _world_points(Ts, _geometry_points(robot, _links_moved_by(robot, 2)))
        centre = pts.mean(axis=0) if len(pts) else o[2]
        P2 = o[2] + float((centre - o[2]) @ a[2]) * a[2]
        what = "the elbow (J3's axis) to past the wrist (J4's point nearest J5's axis)"
    W = _feet_at(o[3], a[3], o[4], a[4], P2)[0]
    names = ", ".join(robot.link_names[i] for i in housing_links)
    housing = _sweep(robot, sweep, housing_links)
    warnings = []
    if len(housing) == 0:
        e, note = 0.0, f"{what}; {names} has no collision geometry to cover"
    else:
        e, cx = _extension(P2, W, housing, kp)
        note = f"{what}, {e * 1e3:.0f} mm past it so that D_min covers {names}"
        if cx > kp + 1e-9:
            warnings.append(
                f"forearm: D_min does not cover all of {names} (its farthest point is at "
                f"Cx {cx:.3f} > Kp {kp}): the field protects that link only in part"
            )
    P1 = W + e * (W - P2) / np.linalg.norm(W - P2)
    fore = ProtectedLink(
        name="forearm",
        link=robot.link_names[link],
        p1=_in_link(Ts, link, P1),
        p2=_in_link(Ts, link, P2),
        transfer="direct",
        note=note,
    )
    return fore, warnings


def enclosing_foci(
    points: FloatArray, axes: FloatArray, kp: float
) -> tuple[FloatArray, FloatArray, float]:
    """The foci of the smallest ellipsoid ``Cx = kp`` that contains ``points`` (N, 3),
    centred on the points' bounding box in the frame of one of ``axes`` (K, 3 unit
    directions: the one giving the smallest ellipsoid): ``(P1, P2, c)``, ``c`` half the
    focal distance (m). ``P1`` is the focus on the positive side of the axis.

    An ellipsoid ``Cx = K`` about foci ``m +- c u`` has semi-axes ``K c`` and ``c
    sqrt(K^2 - 1)``: a point at ``x`` along ``u`` and ``r`` from the axis is inside it
    while ``c^2 >= x^2 / K^2 + r^2 / (K^2 - 1)``, so the smallest ``c`` is the largest of
    that over the points."""
    best: tuple[float, FloatArray, FloatArray] | None = None
    for u in axes:
        u = u / np.linalg.norm(u)
        v = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        v /= np.linalg.norm(v)
        frame = np.stack([u, v, np.cross(u, v)])
        local = points @ frame.T
        centre = 0.5 * (local.min(axis=0) + local.max(axis=0))
        d = local - centre
        c = float(
            np.sqrt(np.max(d[:, 0] ** 2 / kp**2 + (d[:, 1] ** 2 + d[:, 2] ** 2) / (kp**2 - 1)))
        )
        if best is None or c < best[0]:
            best = (c, centre @ frame, u)
    assert best is not None
    c, m, u = best
    c = max(c, 1e-3)
    return m + c * u, m - c * u, c


#: The Kp tried for the wrist, flange and tool: the one with the smallest D_min is kept
#: (the arm links' 1.1 makes a cigar 2.4 times longer than wide, far too long for a
#: compact wrist housing).
SMALL_LINK_KP = tuple(float(k) for k in np.round(np.arange(1.05, 3.001, 0.05), 2))


def fit_small_link(
    points: FloatArray, axes: FloatArray
) -> tuple[FloatArray, FloatArray, float, float]:
    """:func:`enclosing_foci` with Kp chosen among :data:`SMALL_LINK_KP` for the
    smallest D_min (its volume ``Kp (Kp^2 - 1) c^3``): ``(P1, P2, c, Kp)``."""
    best = None
    for kp in SMALL_LINK_KP:
        P1, P2, c = enclosing_foci(points, axes, kp)
        volume = kp * (kp * kp - 1.0) * c**3
        if best is None or volume < best[0]:
            best = (volume, P1, P2, c, kp)
    assert best is not None
    return best[1], best[2], best[3], best[4]


def shell_er(c: float, kp: float, shell_m: float = SMALL_LINK_SHELL_M) -> float:
    """The Er that makes an ellipsoid of half focal distance ``c`` (m) reach ``shell_m``
    beyond its D_min (``Cx = kp``) across its axis: D_max's semi-minor axis ``c
    sqrt((Kp + Er)^2 - 1)`` is D_min's plus ``shell_m``."""
    b = c * math.sqrt(kp * kp - 1.0) + shell_m
    return math.sqrt((b / c) ** 2 + 1.0) - kp


def _principal_axes(points: FloatArray) -> FloatArray:
    """The points' principal directions (3, 3), rows."""
    d = points - points.mean(axis=0)
    return np.linalg.eigh(d.T @ d)[1].T


def _small_link(
    robot: Robot, Ts: FloatArray, zp_a: FloatArray, j: int, name: str
) -> ProtectedLink | None:
    """The field of the link joint ``j`` moves (with the fixed links after it), sized on
    its collision geometry (None without any), in that link's frame."""
    link = _child_of_joint(robot, j)
    parts = _geometry_points(robot, _links_moved_by(robot, j))
    pts = _world_points(Ts, parts)
    if len(pts) < 2:
        return None
    axes = np.vstack([_principal_axes(pts), zp_a[j][None, :]])
    P1, P2, c, kp = fit_small_link(pts, axes)
    ahead = Ts[-1, :3, 3] + 0.1 * Ts[-1, :3, 2]  # a point beyond the flange
    if np.linalg.norm(P1 - ahead) > np.linalg.norm(P2 - ahead):
        P1, P2 = P2, P1  # P1 the focus nearer the nozzle, where the force acts (eq. 8)
    names = ", ".join(robot.link_names[i] for i in _links_moved_by(robot, j))
    return ProtectedLink(
        name=name,
        link=robot.link_names[link],
        p1=_in_link(Ts, link, P1),
        p2=_in_link(Ts, link, P2),
        transfer="direct",
        note=f"D_min the smallest ellipsoid holding {names} ({2 * c * 1e3:.0f} mm between the foci)",
        er=shell_er(c, kp),
        kp=kp,
    )


def tool_link(
    robot: Robot, T_flange_nozzle: FloatArray, radius_m: float = TOOL_RADIUS_M
) -> ProtectedLink | None:  # fmt: skip
    """The spray gun's field, in the flange's frame: D_min the smallest ellipsoid that
    holds the capsule of ``radius_m`` from the flange to the nozzle (the exact check's
    tool body); None for a tool offset shorter than :data:`TOOL_MIN_LENGTH_M`."""
    t = np.asarray(T_flange_nozzle, dtype=np.float64)[:3, 3]
    length = float(np.linalg.norm(t))
    if length < TOOL_MIN_LENGTH_M:
        return None
    u = t / length
    v = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    v /= np.linalg.norm(v)
    a = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)[:, None]
    ring = radius_m * (np.cos(a) * v + np.sin(a) * np.cross(u, v))
    pts = np.vstack([ring, ring + t, -radius_m * u, t + radius_m * u])
    P1, P2, c, kp = fit_small_link(pts, u[None, :])
    return ProtectedLink(
        name="tool",
        link=robot.link_names[-1],
        p1=tuple(float(v) for v in P1),  # type: ignore[arg-type]
        p2=tuple(float(v) for v in P2),  # type: ignore[arg-type]
        transfer="direct",
        note=f"D_min holds the gun's capsule ({length * 1e3:.0f} mm, radius {radius_m * 1e3:.0f} mm)",
        er=shell_er(c, kp),
        kp=kp,
    )


def protected_links(
    robot: Robot, kp: float = ARM_KP, T_flange_nozzle: FloatArray | None = None
) -> DerivedLinks:
    """The forearm, the upper arm, the wrist, the flange and (given the tool's pose on
    the flange) the tool of any 6-revolute arm, from its joint axes and its collision
    geometry (the stream is the stream link; it needs no geometry)."""
    base = robot.with_base_pose(np.eye(4))
    Ts = base.fk(np.zeros(robot.n_joints))
    zp = zero_pose_axes(robot)
    fore, warnings = _forearm(robot, Ts, zp.o, zp.a, kp)
    upper = _upper_arm(robot, Ts, zp.o, zp.a)
    links = [fore, upper]
    roll = fore.link != robot.link_names[_child_of_joint(robot, 2)]
    small_links = ((2, "elbow"),) if roll else ()  # a UR-style forearm is J3's child
    for j, name in (*small_links, (4, "wrist"), (5, "flange")):
        small = _small_link(base, Ts, zp.a, j, name)
        if small is not None:
            links.append(small)
    if T_flange_nozzle is not None and (tool := tool_link(base, T_flange_nozzle)) is not None:
        links.append(tool)
    for f in links:
        if math.dist(f.p1, f.p2) < 1e-3:
            warnings.append(f"{f.name}: its foci nearly coincide; give fields: by hand")
    return DerivedLinks(tuple(links), tuple(warnings))


# ---------------------------------------------------------------------------------------
# the start configuration


def limit_margin(robot: Robot, q: FloatArray) -> float:
    """The smallest of each joint's distance to its nearer limit as a fraction of half
    its range (1: every joint mid-range, 0: one at a limit)."""
    half = 0.5 * (robot.upper - robot.lower)
    return float(np.min(np.minimum(q - robot.lower, robot.upper - q) / half))


def start_configuration(ik: IKSolver, T_world_flange: FloatArray) -> FloatArray:
    """The IK solution of ``T_world_flange`` with the most margin to the joint limits
    (each wrap nearest mid-range).

    Raises:
        IKError: no solution (out of reach, beyond a limit...).
    """
    r = ik.robot
    sols = ik.solve_all(T_world_flange, wrap_near=0.5 * (r.lower + r.upper))
    return np.asarray(max(sols, key=lambda q: limit_margin(r, q)), dtype=np.float64)


def mid_range(robot: Robot) -> tuple[float, ...]:
    """Each joint in the middle of its range (within one turn of zero)."""
    mid = 0.5 * (robot.lower + robot.upper)
    return tuple(float(v) for v in np.clip(mid, -math.pi, math.pi))


# ---------------------------------------------------------------------------------------
# the report


def reach_m(robot: Robot, n: int = 4096) -> float:
    """How far the flange gets from J1's axis (m), the largest over ``n`` random in-limit
    configurations (seeded: the same every time)."""
    base = robot.with_base_pose(np.eye(4))
    zp = zero_pose_axes(robot)
    tips = base.fk(base.random_configurations(n, np.random.default_rng(0)))[:, -1, :3, 3]
    d = tips - zp.o[0]
    return float(np.linalg.norm(d - np.outer(d @ zp.a[0], zp.a[0]), axis=1).max())


@dataclass(frozen=True)
class RobotReport:
    """What ``ff3d robot`` prints about an arm."""

    robot: Robot
    ik: IKSolver
    derived: DerivedLinks
    reach_m: float
    warnings: tuple[str, ...] = field(default=())


def geometry_warnings(robot: Robot) -> list[str]:
    """Moving links the exact check cannot see, joints without a speed limit."""
    out = []
    with_geometry = {s.link for s in robot.collision}
    for i in range(robot.n_links):
        if robot.joint_of_link[i] >= 0 and i not in with_geometry:
            out.append(
                f"link {robot.link_names[i]!r} has no collision geometry: the exact check "
                "cannot see it"
            )
    for name, v in zip(robot.joint_names, robot.velocity_limits):
        if not math.isfinite(v):
            out.append(f"joint {name!r} has no velocity limit: its speed is not checked")
    return out


def robot_report(robot: Robot) -> RobotReport:
    """Everything ``ff3d robot`` prints: the IK it gets, the derived protected links, the
    reach and the warnings."""
    ik = IKSolver(robot)
    derived = protected_links(robot)
    return RobotReport(
        robot=robot,
        ik=ik,
        derived=derived,
        reach_m=reach_m(robot),
        warnings=robot.warnings + tuple(geometry_warnings(robot)) + derived.warnings,
    )


__all__ = [
    "SMALL_LINK_SHELL_M",
    "TOOL_RADIUS_M",
    "DerivedLinks",
    "ProtectedLink",
    "RobotReport",
    "enclosing_foci",
    "geometry_warnings",
    "limit_margin",
    "mid_range",
    "protected_links",
    "reach_m",
    "robot_report",
    "shape_points",
    "shell_er",
    "start_configuration",
    "tool_link",
]
