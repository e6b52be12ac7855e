"""Analytic inverse kinematics for Ortho-Parallel-Wrist (OPW) arms.

The closed form is Brandstötter, Angerer and Hofbaur (2014), "An analytical solution of
the inverse kinematics problem of industrial serial manipulators with an ortho-parallel
basis and a spherical wrist": up to 8 solutions per flange pose. The seven OPW
parameters (a1, a2, b, c1, c2, c3, c4) are derived from the URDF's joint geometry
(:func:`opw_parameters`), and an arm that is not OPW is refused.

Selection (paper eq. 19): the in-limit solution nearest to the previous configuration in
a weighted joint distance (weights 1/velocity limit: time to get there), choosing for each
joint the 2*pi wrap nearest to the previous angle (J4 and J6 span more than a turn), and
at the wrist singularity (J5 = 0) keeping J4 where it was so that the wrist does not flip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d.errors import (
    IKError,
    InvalidPoseError,
    JointLimitError,
    RobotModelError,
    SingularError,
    UnreachableError,
)
from ff3d.robot import Robot
from ff3d.transforms import ORTHONORMAL_TOL, FloatArray

#: Geometry tolerance for deriving OPW parameters from a URDF (m and unit vectors).
OPW_GEOMETRY_TOL = 1e-9
#: |sin J5| below which the wrist is treated as singular (J4 kept, J6 takes the rest).
WRIST_SINGULAR_SIN = 1e-10
#: Wrist-centre distance from the J1 axis below which J1 is free (m).
SHOULDER_SINGULAR_M = 1e-12
#: acos arguments beyond +-1 by less than this count as on the boundary of the workspace.
ACOS_SLACK = 1e-10

# status codes shared with the planner kernel
IK_OK = 0
IK_NOT_FINITE = 1
IK_NOT_ORTHONORMAL = 2
IK_UNREACHABLE = 3
IK_JOINT_LIMIT = 4
IK_SINGULAR = 5
IK_REASONS = {
    IK_OK: "ok",
    IK_NOT_FINITE: "invalid pose",
    IK_NOT_ORTHONORMAL: "invalid pose",
    IK_UNREACHABLE: "out of reach",
    IK_JOINT_LIMIT: "joint limit",
    IK_SINGULAR: "singular",
}


class NotOPWError(RobotModelError):
    """The arm's joint geometry is not of the ortho-parallel, spherical-wrist class."""


@dataclass(frozen=True)
class OPWParameters:
    """The OPW description of an arm (m), with per-joint sign flips and zero offsets (rad).

    ``R_opw_flange`` is the flange frame's orientation in the zero pose relative to the
    base (identity for the Denso URDF): IK works on ``T_base_flange @ R_opw_flange^T``.
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    signs: tuple[float, ...] = (1.0,) * 6
    offsets: tuple[float, ...] = (0.0,) * 6
    R_opw_flange: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )

    def as_array(self) -> FloatArray:
        return np.array([self.a1, self.a2, self.b, self.c1, self.c2, self.c3, self.c4])

    @property
    def wrist_reach_m(self) -> float:
        """Largest distance from the shoulder axis (J2) to the wrist centre."""
        return self.c2 + math.hypot(self.a2, self.c3)


def _axis_sign(v: FloatArray, ref: tuple[float, float, float], what: str) -> float:
    d = float(np.dot(v, ref))
    if abs(abs(d) - 1.0) > OPW_GEOMETRY_TOL:
        raise NotOPWError(
            f"not an OPW arm: {what} is {np.round(v, 6).tolist()} in the zero pose, expected +-{list(ref)}"
        )
    return 1.0 if d > 0 else -1.0


def opw_parameters(robot: Robot) -> OPWParameters:
    """Derive the OPW parameters from the arm's zero-pose joint geometry.

    The zero pose must be OPW's (J1 vertical through the base origin, J2 and J3 along the
    base y axis, the arm straight up, J4 and J6 vertical, J5 along y, J4-J6 meeting at the
    wrist centre). Anything else raises :class:`NotOPWError` saying which condition fails.
    """
    if robot.n_joints != 6:
        raise NotOPWError(f"not an OPW arm: {robot.n_joints} revolute joints, need 6")
    base = robot.with_base_pose(np.eye(4))
    Ts = base.fk(np.zeros(6))
    origins, axes = [], []
    for i in range(base.n_links):
        j = base.joint_of_link[i]
        if j < 0:
            continue
        T_joint = Ts[i - 1] @ base.Ts_parent_joint[i]  # joint frame before its rotation
        origins.append(T_joint[:3, 3])
        axes.append(T_joint[:3, :3] @ base.axes[i])
    o, a = np.array(origins), np.array(axes)
    z, y = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    signs = (
        _axis_sign(a[0], z, "joint 1's axis"),
        _axis_sign(a[1], y, "joint 2's axis"),
        _axis_sign(a[2], y, "joint 3's axis"),
        _axis_sign(a[3], z, "joint 4's axis (the forearm, arm straight up)"),
        _axis_sign(a[4], y, "joint 5's axis"),
        _axis_sign(a[5], z, "joint 6's axis"),
    )
    tol = OPW_GEOMETRY_TOL
    if np.hypot(o[0, 0], o[0, 1]) > tol:
        raise NotOPWError(
            f"not an OPW arm: joint 1's axis does not pass through the base origin (at {o[0, :2].tolist()})"
        )
    if abs(o[2, 0] - o[1, 0]) > tol:
        raise NotOPWError(
            "not an OPW arm: joints 2 and 3 are not one above the other in the zero pose"
        )
    wrist = np.array([o[3, 0], o[3, 1], o[4, 2]])
    if abs(o[4, 0] - o[3, 0]) > tol or abs(o[5, 0] - o[3, 0]) > tol or abs(o[5, 1] - o[3, 1]) > tol:
        raise NotOPWError(
            "not an OPW arm: joints 4, 5 and 6 do not meet in one point (no spherical wrist)"
        )
    T_flange = Ts[-1]
    if np.abs(T_flange[:2, 3] - wrist[:2]).max() > tol:
        raise NotOPWError("not an OPW arm: the flange is not on joint 6's axis")
    params = OPWParameters(
        a1=float(o[1, 0]),
        a2=float(wrist[0] - o[2, 0]),
        b=float(wrist[1]),
        c1=float(o[1, 2]),
        c2=float(o[2, 2] - o[1, 2]),
        c3=float(wrist[2] - o[2, 2]),
        c4=float(T_flange[2, 3] - wrist[2]),
        signs=signs,
        R_opw_flange=tuple(tuple(float(v) for v in row) for row in T_flange[:3, :3]),
    )
    # The final word: the derived parameters must reproduce the chain.
    rng = np.random.default_rng(0)
    solver = IKSolver(base, params=params)
    for q in base.random_configurations(16, rng):
        sols = solver.solve_all(base.fk(q)[-1], wrap_near=q)
        if len(sols) == 0 or np.abs(sols - q).max(axis=1).min() > 1e-6:
            raise NotOPWError(
                "not an OPW arm: the derived OPW parameters do not reproduce the chain's FK"
            )
    return params


@nb.njit(cache=True)
def _wrap_into_limits(theta, lo, hi, near):  # pragma: no cover - compiled
    """The angle ``theta + 2 pi k`` within [lo, hi] nearest to ``near``; NaN if none."""
    two_pi = 2.0 * math.pi
    k0 = math.floor((near - theta) / two_pi + 0.5)
    best = math.nan
    best_d = math.inf
    for dk in (-1.0, 0.0, 1.0, -2.0, 2.0):
        t = theta + (k0 + dk) * two_pi
        if t >= lo - 1e-12 and t <= hi + 1e-12:
            d = abs(t - near)
            if d < best_d:
                best_d = d
                best = min(hi, max(lo, t))
    return best


@nb.njit(cache=True)
def _clamped_acos(x):  # pragma: no cover - compiled
    if x > 1.0:
        return 0.0
    if x < -1.0:
        return math.pi
    return math.acos(x)


@nb.njit(cache=True)
def opw_solutions_nb(params, R, p, q_prev, has_prev, sols, ok, info):  # pragma: no cover
    """All 8 OPW solutions (raw angles, before signs/offsets) of the flange pose (R, p).

    ``ok[i]`` is False where a shoulder branch is out of reach. ``info[0]`` receives the
    smallest out-of-reach distance (m) when both branches are out of reach.
    Returns True if the pose was singular and ``has_prev`` was False.
    """
    a1, a2, b, c1, c2, c3, c4 = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
        params[6],
    )
    cx = p[0] - c4 * R[0, 2]
    cy = p[1] - c4 * R[1, 2]
    cz = p[2] - c4 * R[2, 2]
    singular_free = False
    r2 = cx * cx + cy * cy - b * b
    for i in range(8):
        ok[i] = True
    info[0] = 0.0
    if r2 < 0.0:
        for i in range(8):
            ok[i] = False
        info[0] = math.sqrt(-r2)
        return False
    nx1 = math.sqrt(r2) - a1
    if math.sqrt(cx * cx + cy * cy) < SHOULDER_SINGULAR_M and abs(b) < SHOULDER_SINGULAR_M:
        # wrist centre on the J1 axis: J1 is free; keep it where it was
        if has_prev:
            tmp1 = q_prev[0]
        else:
            tmp1 = 0.0
            singular_free = True
    else:
        tmp1 = math.atan2(cy, cx)
    tmp2 = math.atan2(b, nx1 + a1)
    t1_i = tmp1 - tmp2
    t1_ii = tmp1 + tmp2 - math.pi
    tmp3 = cz - c1
    s1_2 = nx1 * nx1 + tmp3 * tmp3
    tmp4 = nx1 + 2.0 * a1
    s2_2 = tmp4 * tmp4 + tmp3 * tmp3
    kappa = math.sqrt(a2 * a2 + c3 * c3)
    s1 = math.sqrt(s1_2)
    s2 = math.sqrt(s2_2)
    lo_r = abs(c2 - kappa)
    hi_r = c2 + kappa
    miss1 = max(s1 - hi_r, lo_r - s1, 0.0)
    miss2 = max(s2 - hi_r, lo_r - s2, 0.0)
    arg2_i = (s1_2 + c2 * c2 - kappa * kappa) / (2.0 * s1 * c2) if s1 > 0 else 2.0
    arg2_ii = (s2_2 + c2 * c2 - kappa * kappa) / (2.0 * s2 * c2) if s2 > 0 else 2.0
    arg3_i = (s1_2 - c2 * c2 - kappa * kappa) / (2.0 * c2 * kappa)
    arg3_ii = (s2_2 - c2 * c2 - kappa * kappa) / (2.0 * c2 * kappa)
    reach1 = (
        miss1 <= ACOS_SLACK * hi_r
        and abs(arg2_i) <= 1.0 + ACOS_SLACK
        and abs(arg3_i) <= 1.0 + ACOS_SLACK
    )
    reach2 = (
        miss2 <= ACOS_SLACK * hi_r
        and abs(arg2_ii) <= 1.0 + ACOS_SLACK
        and abs(arg3_ii) <= 1.0 + ACOS_SLACK
    )
    if not reach1 and not reach2:
        info[0] = min(miss1, miss2)
        for i in range(8):
            ok[i] = False
        return False
    psi3 = math.atan2(a2, c3)
    g1 = math.atan2(nx1, tmp3)
    g2 = math.atan2(tmp4, tmp3)
    ac2_i = _clamped_acos(arg2_i)
    ac2_ii = _clamped_acos(arg2_ii)
    ac3_i = _clamped_acos(arg3_i)
    ac3_ii = _clamped_acos(arg3_ii)
    t1s = (t1_i, t1_i, t1_ii, t1_ii)
    t2s = (-ac2_i + g1, ac2_i + g1, -ac2_ii - g2, ac2_ii - g2)
    t3s = (ac3_i - psi3, -ac3_i - psi3, ac3_ii - psi3, -ac3_ii - psi3)
    reach = (reach1, reach1, reach2, reach2)
    for k in range(4):
        t1, t2, t3 = t1s[k], t2s[k], t3s[k]
        if not reach[k]:
            ok[k] = False
            ok[k + 4] = False
            continue
        s1p, c1p = math.sin(t1), math.cos(t1)
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        # R36 = Ry(-(t2+t3)) Rz(-t1) R: the wrist's rotation in the forearm frame
        m00 = c1p * R[0, 0] + s1p * R[1, 0]
        m02 = c1p * R[0, 2] + s1p * R[1, 2]
        m10 = -s1p * R[0, 0] + c1p * R[1, 0]
        m12 = -s1p * R[0, 2] + c1p * R[1, 2]
        r00 = c23 * m00 - s23 * R[2, 0]
        r02 = c23 * m02 - s23 * R[2, 2]
        r10, r12 = m10, m12
        r20 = s23 * m00 + c23 * R[2, 0]
        r22 = s23 * m02 + c23 * R[2, 2]
        # R36 = Rz(t4) Ry(t5) Rz(t6): its third column is (c4 s5, s4 s5, c5)
        s5 = math.sqrt(max(0.0, r02 * r02 + r12 * r12))
        t5 = math.atan2(s5, r22)
        for w in range(2):
            # the two wrist flips: (t4, t5) and (t4 + pi, -t5)
            if s5 < WRIST_SINGULAR_SIN:
                # J4 and J6 only matter through their sum: keep J4 (no flip)
                t4 = q_prev[3] if has_prev else 0.0
                if not has_prev:
                    singular_free = True
            else:
                t4 = math.atan2(r12, r02)
            t5w = t5
            if w == 1:
                t4 += math.pi
                t5w = -t5
            # t6 from the residual Rz(t6) = Ry(-t5) Rz(-t4) R36 (column 0), so that it is
            # consistent with t4 and t5 even close to the singularity
            c4w, s4w = math.cos(t4), math.sin(t4)
            n00 = c4w * r00 + s4w * r10
            n10 = -s4w * r00 + c4w * r10
            t6 = math.atan2(n10, math.cos(t5w) * n00 - math.sin(t5w) * r20)
            idx = k + 4 * w
            sols[idx, 0] = t1
            sols[idx, 1] = t2
            sols[idx, 2] = t3
            sols[idx, 3] = t4
            sols[idx, 4] = t5w
            sols[idx, 5] = t6
    return singular_free


@nb.njit(cache=True)
def _pose_status(T):  # pragma: no cover - compiled
    for r in range(4):
        for c in range(4):
            if not math.isfinite(T[r, c]):
                return IK_NOT_FINITE
    err = 0.0
    for a in range(3):
        for b in range(3):
            d = T[0, a] * T[0, b] + T[1, a] * T[1, b] + T[2, a] * T[2, b]
            if a == b:
                d -= 1.0
            err = max(err, abs(d))
    det = (
        T[0, 0] * (T[1, 1] * T[2, 2] - T[1, 2] * T[2, 1])
        - T[0, 1] * (T[1, 0] * T[2, 2] - T[1, 2] * T[2, 0])
        + T[0, 2] * (T[1, 0] * T[2, 1] - T[1, 1] * T[2, 0])
    )
    if err > ORTHONORMAL_TOL or abs(det - 1.0) > ORTHONORMAL_TOL:
        return IK_NOT_ORTHONORMAL
    return IK_OK


@nb.njit(cache=True, inline="always")
def _opw_pose(T_base_world, R_opw_flange, T_world_flange, R, p):  # pragma: no cover
    """The flange pose in the base frame, in OPW's flange orientation: ``R`` (3, 3) and
    ``p`` (3,) of ``T_base_world @ T_world_flange @ R_opw_flange^T``."""
    Tb = np.empty((4, 4))
    for r in range(4):
        for c in range(4):
            Tb[r, c] = (
                T_base_world[r, 0] * T_world_flange[0, c]
                + T_base_world[r, 1] * T_world_flange[1, c]
                + T_base_world[r, 2] * T_world_flange[2, c]
                + T_base_world[r, 3] * T_world_flange[3, c]
            )
    for r in range(3):
        for c in range(3):
            R[r, c] = (
                Tb[r, 0] * R_opw_flange[c, 0]
                + Tb[r, 1] * R_opw_flange[c, 1]
                + Tb[r, 2] * R_opw_flange[c, 2]
            )
        p[r] = Tb[r, 3]


@nb.njit(cache=True)
def ik_all_nb(ik_args, T_world_flange, wrap_near, has_prev, out, valid, info):  # pragma: no cover
    """All solutions mapped into joint limits (wrapped near ``wrap_near``).

    ``ik_args`` is :meth:`IKSolver.kernel_args`. ``out`` (8, 6) receives the solutions,
    ``valid`` (8,) which are usable. ``info``: [0] out-of-reach distance, [1] joint index
    that broke a limit, [2] its value. Returns an IK status code.
    """
    params, signs, offsets, R_opw_flange, T_base_world, lower, upper, _ = ik_args
    status = _pose_status(T_world_flange)
    if status != IK_OK:
        return status
    R = np.empty((3, 3))
    p = np.empty(3)
    _opw_pose(T_base_world, R_opw_flange, T_world_flange, R, p)
    raw_prev = np.empty(6)
    for j in range(6):
        raw_prev[j] = wrap_near[j] * signs[j] - offsets[j]
    raw = np.empty((8, 6))
    ok = np.empty(8, dtype=np.bool_)
    singular = opw_solutions_nb(params, R, p, raw_prev, has_prev, raw, ok, info)
    any_geom = False
    best_violation = math.inf
    info[1] = -1.0
    info[2] = 0.0
    for i in range(8):
        valid[i] = False
        if not ok[i]:
            continue
        any_geom = True
        good = True
        for j in range(6):
            theta = (raw[i, j] + offsets[j]) * signs[j]
            t = _wrap_into_limits(theta, lower[j], upper[j], wrap_near[j])
            if math.isnan(t):
                good = False
                # how far outside the limits is the nearest wrap of this angle?
                two_pi = 2.0 * math.pi
                mid = 0.5 * (lower[j] + upper[j])
                tw = theta + two_pi * math.floor((mid - theta) / two_pi + 0.5)
                v = max(lower[j] - tw, tw - upper[j])
                if v < best_violation:
                    best_violation = v
                    info[1] = j
                    info[2] = tw
                break
            out[i, j] = t
        valid[i] = good
    if not any_geom:
        return IK_UNREACHABLE
    n_valid = 0
    for i in range(8):
        if valid[i]:
            n_valid += 1
    if n_valid == 0:
        return IK_JOINT_LIMIT
    if singular:
        return IK_SINGULAR
    return IK_OK


@nb.njit(cache=True)
def ik_nearest_nb(ik_args, T_world_flange, q_prev, has_prev, q_out, info):  # pragma: no cover
    """The in-limit solution nearest to ``q_prev`` (weighted squared distance, the weights
    of ``ik_args``) into ``q_out``."""
    weights = ik_args[7]
    sols = np.empty((8, 6))
    valid = np.empty(8, dtype=np.bool_)
    status = ik_all_nb(ik_args, T_world_flange, q_prev, has_prev, sols, valid, info)
    if status != IK_OK and not (status == IK_SINGULAR and has_prev):
        return status
    best = -1
    best_d = math.inf
    for i in range(8):
        if not valid[i]:
            continue
        d = 0.0
        for j in range(6):
            e = sols[i, j] - q_prev[j]
            d += weights[j] * e * e
        if d < best_d:
            best_d = d
            best = i
    for j in range(6):
        q_out[j] = sols[best, j]
    return IK_OK


class IKSolver:
    """Analytic IK of an OPW arm's flange (the URDF's tip link) in the world frame.

    Args:
        robot: the arm; its base pose is taken into account.
        weights: per-joint weights of the selection distance (default 1/velocity limit).
        params: OPW parameters (default: derived from the robot).
    """

    def __init__(
        self, robot: Robot, weights: ArrayLike | None = None, params: OPWParameters | None = None
    ):
        self.robot = robot
        self.params = params if params is not None else opw_parameters(robot)
        if weights is None:
            v = robot.velocity_limits
            weights = np.where(np.isfinite(v), 1.0 / v, 1.0)
            weights = weights / weights.max()
        self.weights = np.asarray(weights, dtype=np.float64)
        if self.weights.shape != (6,) or np.any(self.weights <= 0):
            raise ValueError(f"IK weights: expected 6 positive numbers, got {self.weights}")
        self._kernel = (
            self.params.as_array(),
            np.array(self.params.signs),
            np.array(self.params.offsets),
            np.array(self.params.R_opw_flange),
            np.linalg.inv(robot.T_world_base),
            robot.lower,
            robot.upper,
            self.weights,
        )
        self._info = np.zeros(3)

    def kernel_args(self) -> tuple:
        """The arm for the compiled IK (:func:`ik_all_nb`, :func:`ik_nearest_nb`):
        ``(OPW parameters (7,), signs (6,), offsets (6,), R_opw_flange (3, 3),
        T_base_world (4, 4), lower (6,), upper (6,), weights (6,))``."""
        return self._kernel

    def _check(self, T: ArrayLike) -> FloatArray:
        T = np.ascontiguousarray(T, dtype=np.float64)
        if T.shape != (4, 4):
            raise InvalidPoseError(f"flange pose: expected a (4, 4) matrix, got shape {T.shape}")
        return T

    def error_for(self, status: int, T: FloatArray, info: FloatArray) -> IKError:
        """The exception that explains a kernel status code for flange pose ``T``."""
        if status == IK_NOT_FINITE:
            return InvalidPoseError("flange pose contains NaN or infinite values")
        if status == IK_NOT_ORTHONORMAL:
            R = T[:3, :3]
            err = float(np.abs(R.T @ R - np.eye(3)).max())
            return InvalidPoseError(
                f"flange pose rotation is not orthonormal (max |R^T R - I| = {err:.3g}, det = {np.linalg.det(R):.6g})"
            )
        if status == IK_UNREACHABLE:
            d = float(info[0])
            wc = T[:3, 3] - self.params.c4 * T[:3, 2]
            return UnreachableError(
                f"out of reach by {d:.4f} m: wrist centre at {np.round(wc, 4).tolist()} m (world), "
                f"the arm reaches {self.params.wrist_reach_m:.4f} m from its shoulder axis",
                d,
            )
        if status == IK_JOINT_LIMIT:
            j = int(info[1])
            name = self.robot.joint_names[j]
            v = float(info[2])
            return JointLimitError(
                f"beyond the limit of {name}: it would be {math.degrees(v):.2f} deg, limits "
                f"[{math.degrees(self.robot.lower[j]):.1f}, {math.degrees(self.robot.upper[j]):.1f}] deg",
                name,
                v,
            )
        if status == IK_SINGULAR:
            return SingularError(
                "singular pose (wrist centre on the J1 axis or J5 = 0): infinitely many solutions; pass q_prev to choose"
            )
        return IKError(f"IK status {status}")

    def _raise(self, status: int, T: FloatArray, info: FloatArray) -> None:
        raise self.error_for(status, T, info)

    def solve_all(
        self, T_world_flange: ArrayLike, wrap_near: ArrayLike | None = None
    ) -> FloatArray:
        """Every in-limit solution ``(k, 6)``, k <= 8 (duplicates removed).

        Each joint's 2*pi wrap is chosen nearest to ``wrap_near`` (default: zeros).
        Raises :class:`IKError` subclasses when no solution is usable.
        """
        T = self._check(T_world_flange)
        near = np.zeros(6) if wrap_near is None else np.asarray(wrap_near, dtype=np.float64)
        sols = np.empty((8, 6))
        valid = np.empty(8, dtype=np.bool_)
        status = ik_all_nb(self._kernel, T, near, wrap_near is not None, sols, valid, self._info)
        if status not in (IK_OK,) and not (status == IK_SINGULAR and np.any(valid)):
            self._raise(status, T, self._info)
        out = sols[valid]
        if len(out) > 1:  # at the workspace boundary the branches coincide
            keep = [0]
            for i in range(1, len(out)):
                if np.abs(out[keep] - out[i]).max(axis=1).min() > 1e-12:
                    keep.append(i)
            out = out[keep]
        return out

    def solve(self, T_world_flange: ArrayLike, q_prev: ArrayLike | None = None) -> FloatArray:
        """The in-limit solution nearest to ``q_prev`` (6,), rad.

        Raises:
            InvalidPoseError: NaN/inf or a non-orthonormal rotation.
            UnreachableError: the wrist centre is outside the workspace (by ``distance_m``).
            JointLimitError: every solution breaks a limit (``joint`` names it).
            SingularError: a singular pose and no ``q_prev`` to choose by.
        """
        T = self._check(T_world_flange)
        has_prev = q_prev is not None
        prev = np.zeros(6) if q_prev is None else np.ascontiguousarray(q_prev, dtype=np.float64)
        if prev.shape != (6,) or not np.all(np.isfinite(prev)):
            raise ValueError(f"q_prev: expected 6 finite joint angles, got {prev}")
        q = np.empty(6)
        status = ik_nearest_nb(self._kernel, T, prev, has_prev, q, self._info)
        if status != IK_OK:
            self._raise(status, T, self._info)
        return q
