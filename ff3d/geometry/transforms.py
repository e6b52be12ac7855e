"""SO(3) and SE(3) helpers: exp, log, composition, inversion, interpolation.

Conventions: rotations are ``(..., 3, 3)`` matrices, poses ``(..., 4, 4)``
homogeneous matrices, rotation vectors ``(..., 3)`` (axis times angle, rad), quaternions
``(..., 4)`` in ``wxyz`` order, twists ``(..., 6)`` as ``(v, w)``. ``T_a_b`` is the pose of
frame b in frame a. Batched functions take any leading shape.

The batched functions lean on scipy's :class:`~scipy.spatial.transform.Rotation`, imported
on first use (scipy.spatial brings its KD-trees, hulls and sparse matrices: a fifth of a
second of a command's start); the three conversions every plan makes (roll-pitch-yaw and
quaternions to matrices, a matrix to a quaternion) are written out here with scipy's own
arithmetic, in its order, so they equal its results bit for bit (the tests compare them).
The ``*_nb`` functions are scalar numba versions for the compiled kernels, tested against
the batched ones.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic
from numpy.typing import ArrayLike

from ff3d._compile import key_on_sources

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: float64 arrays; shapes are stated in each docstring.
FloatArray = np.ndarray

#: Tolerance for "is this a rotation matrix" (orthonormality and determinant).
ORTHONORMAL_TOL = 1e-6


def _as_float(x: ArrayLike, tail: tuple[int, ...], name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape[a.ndim - len(tail) :] != tail:
        raise ValueError(
            f"{name}: expected shape (..., {', '.join(map(str, tail))}), got {a.shape}"
        )
    return a


def skew(w: ArrayLike) -> FloatArray:
    """The cross-product matrix ``[w]x`` of ``(..., 3)`` vectors, shape ``(..., 3, 3)``."""
    w = _as_float(w, (3,), "w")
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def _rotation_class() -> Any:
    """scipy's ``Rotation``, imported when first needed (see the module's docstring)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def _rotations(R: FloatArray) -> Any:
    return _rotation_class().from_matrix(R.reshape(-1, 3, 3))


def so3_exp(w: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` from rotation vectors ``(..., 3)`` (rad)."""
    w = _as_float(w, (3,), "w")
    R = _rotation_class().from_rotvec(w.reshape(-1, 3)).as_matrix()
    return R.reshape(*w.shape[:-1], 3, 3)


def so3_log(R: ArrayLike) -> FloatArray:
    """Rotation vectors ``(..., 3)`` (rad, angle in [0, pi]) of rotation matrices."""
    R = _as_float(R, (3, 3), "R")
    return _rotations(R).as_rotvec().reshape(*R.shape[:-2], 3)


def quat_from_matrix(R: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)``, ``wxyz``, with ``w >= 0``."""
    R = _as_float(R, (3, 3), "R")
    M = R.reshape(-1, 3, 3)
    G = M @ np.swapaxes(M, -1, -2)
    if len(M) and np.abs(G - np.eye(3)).max() <= 1e-13 and np.linalg.det(M).min() > 0:
        q = _canonical(_quat_of_orthogonal(M))  # xyzw
    else:  # scipy's own check (its error), or its nearest rotation of a matrix that is none
        q = _rotations(R).as_quat(canonical=True)
    return np.roll(q, 1, axis=-1).reshape(*R.shape[:-2], 4)


def matrix_from_quat(q: ArrayLike) -> FloatArray:
    """Rotation matrices from quaternions ``(..., 4)`` in ``wxyz`` order (normalised here)."""
    q = _as_float(q, (4,), "q")
    xyzw = np.roll(q.reshape(-1, 4), -1, axis=-1)
    if len(xyzw) == 0 or not np.all(_norm4(xyzw) > 0):  # scipy's error for a zero norm
        return _rotation_class().from_quat(xyzw).as_matrix().reshape(*q.shape[:-1], 3, 3)
    return _matrix_of_quat(xyzw / _norm4(xyzw)[:, None]).reshape(*q.shape[:-1], 3, 3)


def matrix_from_rpy(rpy: ArrayLike) -> FloatArray:
    """URDF roll-pitch-yaw (fixed axes x, y, z; ``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    rpy = _as_float(rpy, (3,), "rpy")
    a = rpy.reshape(-1, 3)
    # scipy's from_euler("xyz"): one quaternion per axis, composed on the left in turn
    q = _axis_quat(a[:, 0], 0)
    q = _compose_quat(_axis_quat(a[:, 1], 1), q)
    q = _compose_quat(_axis_quat(a[:, 2], 2), q)
    return _matrix_of_quat(q).reshape(*rpy.shape[:-1], 3, 3)


# scipy's Rotation arithmetic (quaternions xyzw, shape (N, 4)), operation for operation


def _norm4(q: FloatArray) -> FloatArray:
    return np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3])


def _axis_quat(angle: FloatArray, axis: int) -> FloatArray:
    """The rotation by ``angle`` (N,) about one axis; sine and cosine from the C library
    (as scipy's compiled code calls them, one value at a time)."""
    q = np.zeros((len(angle), 4))
    half = (angle / 2.0).tolist()
    q[:, axis] = [math.sin(h) for h in half]
    q[:, 3] = [math.cos(h) for h in half]
    return q


def _compose_quat(p: FloatArray, q: FloatArray) -> FloatArray:
    c0 = p[:, 1] * q[:, 2] - p[:, 2] * q[:, 1]
    c1 = p[:, 2] * q[:, 0] - p[:, 0] * q[:, 2]
    c2 = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    r = np.empty_like(p)
    r[:, 0] = p[:, 3] * q[:, 0] + q[:, 3] * p[:, 0] + c0
    r[:, 1] = p[:, 3] * q[:, 1] + q[:, 3] * p[:, 1] + c1
    r[:, 2] = p[:, 3] * q[:, 2] + q[:, 3] * p[:, 2] + c2
    r[:, 3] = p[:, 3] * q[:, 3] - p[:, 0] * q[:, 0] - p[:, 1] * q[:, 1] - p[:, 2] * q[:, 2]
    return r


def _matrix_of_quat(q: FloatArray) -> FloatArray:
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    M = np.empty((len(q), 3, 3))
    M[:, 0, 0] = x2 - y2 - z2 + w2
    M[:, 1, 0] = 2 * (xy + zw)
    M[:, 2, 0] = 2 * (xz - yw)
    M[:, 0, 1] = 2 * (xy - zw)
    M[:, 1, 1] = -x2 + y2 - z2 + w2
    M[:, 2, 1] = 2 * (yz + xw)
    M[:, 0, 2] = 2 * (xz + yw)
    M[:, 1, 2] = 2 * (yz - xw)
    M[:, 2, 2] = -x2 - y2 + z2 + w2
    return M


def _quat_of_orthogonal(M: FloatArray) -> FloatArray:
    """The unit quaternions of rotation matrices (N, 3, 3): the largest of the diagonal
    and the trace picks the formula (the first of equals)."""
    trace = M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2]
    choice = np.argmax(np.stack([M[:, 0, 0], M[:, 1, 1], M[:, 2, 2], trace], axis=1), axis=1)
    q = np.empty((len(M), 4))
    for n, c in enumerate(choice.tolist()):
        m = M[n]
        if c == 3:
            q[n] = (m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1 + trace[n])
            continue
        i, j, k = c, (c + 1) % 3, (c + 2) % 3
        q[n, i] = 1 - trace[n] + 2 * m[i, i]
        q[n, j] = m[j, i] + m[i, j]
        q[n, k] = m[k, i] + m[i, k]
        q[n, 3] = m[k, j] - m[j, k]
    return q / _norm4(q)[:, None]


def _canonical(q: FloatArray) -> FloatArray:
    """``w >= 0``; where ``w`` is 0, the first nonzero of x, y, z positive."""
    w0 = q[:, 3] == 0
    flip = (q[:, 3] < 0) | (w0 & (q[:, 0] < 0))
    wx0 = w0 & (q[:, 0] == 0)
    flip |= wx0 & (q[:, 1] < 0)
    flip |= wx0 & (q[:, 1] == 0) & (q[:, 2] < 0)
    return np.where(flip[:, None], -q, q)


def rpy_from_matrix(R: ArrayLike) -> FloatArray:
    """Inverse of :func:`matrix_from_rpy` (for display and files; singular at pitch = +-90 deg)."""
    R = _as_float(R, (3, 3), "R")
    return _rotations(R).as_euler("xyz").reshape(*R.shape[:-2], 3)


def make_pose(R: ArrayLike, p: ArrayLike) -> FloatArray:
    """Poses ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    R = _as_float(R, (3, 3), "R")
    p = _as_float(p, (3,), "p")
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pose_from_xyz_rpy(xyz: ArrayLike, rpy: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
    """A pose from a URDF-style ``xyz`` (m) and ``rpy`` (rad)."""
    return make_pose(matrix_from_rpy(rpy), xyz)


def pose_from_xyz_wxyz(xyz: ArrayLike, wxyz: ArrayLike) -> FloatArray:
    """A pose from a position (m) and a ``wxyz`` quaternion."""
    return make_pose(matrix_from_quat(wxyz), xyz)


def invert(T: ArrayLike) -> FloatArray:
    """Inverse of rigid poses ``(..., 4, 4)``: ``T_b_a`` from ``T_a_b``."""
    T = _as_float(T, (4, 4), "T")
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def compose(*Ts: ArrayLike) -> FloatArray:
    """``T_a_b @ T_b_c @ ...`` with broadcasting."""
    out = _as_float(Ts[0], (4, 4), "T")
    for T in Ts[1:]:
        out = out @ _as_float(T, (4, 4), "T")
    return out


def transform_points(T: ArrayLike, p: ArrayLike) -> FloatArray:
    """Apply poses ``(..., 4, 4)`` to points ``(..., 3)``."""
    T = _as_float(T, (4, 4), "T")
    p = _as_float(p, (3,), "p")
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def _so3_left_jacobian(w: FloatArray) -> FloatArray:
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    t = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1 - np.cos(t)) / t**2)
    b = np.where(small, 1.0 / 6.0, (t - np.sin(t)) / t**3)
    return np.eye(3) + a * K + b * (K @ K)


def se3_exp(xi: ArrayLike) -> FloatArray:
    """Poses from twists ``(..., 6)`` = ``(v, w)`` (m, rad)."""
    xi = _as_float(xi, (6,), "xi")
    v, w = xi[..., :3], xi[..., 3:]
    J = _so3_left_jacobian(w)
    return make_pose(so3_exp(w), np.einsum("...ij,...j->...i", J, v))


def se3_log(T: ArrayLike) -> FloatArray:
    """Twists ``(..., 6)`` = ``(v, w)`` of poses: the inverse of :func:`se3_exp`."""
    T = _as_float(T, (4, 4), "T")
    w = so3_log(T[..., :3, :3])
    J = _so3_left_jacobian(w)
    v = np.linalg.solve(J, T[..., :3, 3][..., None])[..., 0]
    return np.concatenate([v, w], axis=-1)


def slerp(R0: ArrayLike, R1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Geodesic interpolation from ``R0`` (t=0) to ``R1`` (t=1), ``t`` of any shape."""
    R0 = _as_float(R0, (3, 3), "R0")
    R1 = _as_float(R1, (3, 3), "R1")
    t = np.asarray(t, dtype=np.float64)
    from scipy.spatial.transform import Slerp

    s = Slerp([0.0, 1.0], _rotation_class().from_matrix(np.stack([R0, R1])))
    return s(np.clip(t.reshape(-1), 0.0, 1.0)).as_matrix().reshape(*t.shape, 3, 3)


def interpolate_pose(T0: ArrayLike, T1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Pose interpolation: slerp of the rotation, linear in the translation."""
    T0 = _as_float(T0, (4, 4), "T0")
    T1 = _as_float(T1, (4, 4), "T1")
    t = np.asarray(t, dtype=np.float64)
    R = slerp(T0[:3, :3], T1[:3, :3], t)
    p = T0[:3, 3] + np.clip(t, 0, 1)[..., None] * (T1[:3, 3] - T0[:3, 3])
    return make_pose(R, p)


def rotation_between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (both ``(3,)``)."""
    a = _as_float(a, (3,), "a")
    b = _as_float(b, (3,), "b")
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # opposite: any perpendicular axis, half a turn
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return so3_exp(perp / np.linalg.norm(perp) * np.pi)
    return so3_exp(axis / s * math.atan2(s, c))


def is_rotation(R: ArrayLike, tol: float = ORTHONORMAL_TOL) -> bool:
    """True if ``R`` (3, 3) is finite, orthonormal and right-handed within ``tol``."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tol and abs(np.linalg.det(R) - 1) <= tol)


# --- scalar kernels for numba ------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def so3_exp_into_nb(x, y, z, R):  # pragma: no cover - compiled
    """Rodrigues' formula for the rotation vector ``(x, y, z)`` into ``R`` (3, 3), Taylor
    series near zero."""
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < 1e-6:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    R[0, 0] = 1.0 - b * (y * y + z * z)
    R[1, 1] = 1.0 - b * (x * x + z * z)
    R[2, 2] = 1.0 - b * (x * x + y * y)
    R[0, 1] = -a * z + b * x * y
    R[1, 0] = a * z + b * x * y
    R[0, 2] = a * y + b * x * z
    R[2, 0] = -a * y + b * x * z
    R[1, 2] = -a * x + b * y * z
    R[2, 1] = a * x + b * y * z


@nb.njit(cache=True, fastmath=False)
def so3_exp_nb(w: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Rodrigues' formula for one rotation vector (3,), Taylor series near zero."""
    R = np.empty((3, 3))
    so3_exp_into_nb(w[0], w[1], w[2], R)
    return R


@nb.njit(cache=True, inline="always")
def so3_log_parts_nb(r00, r01, r02, r10, r11, r12, r20, r21, r22):  # pragma: no cover
    """The rotation vector ``(x, y, z)`` of the rotation matrix given by its entries,
    robust near 0 and near pi."""
    tr = r00 + r11 + r22
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    v0 = r21 - r12
    v1 = r02 - r20
    v2 = r10 - r01
    s = 0.5 * math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    th = math.atan2(s, c)
    if th < 1e-6:
        f = 0.5 * (1.0 + th * th / 6.0)
        return f * v0, f * v1, f * v2
    if th < math.pi - 1e-4:
        f = th / (2.0 * s)
        return f * v0, f * v1, f * v2
    # near pi: axis from the symmetric part, sign from the skew part
    d0 = math.sqrt(max(0.0, (r00 - c) / (1.0 - c)))
    d1 = math.sqrt(max(0.0, (r11 - c) / (1.0 - c)))
    d2 = math.sqrt(max(0.0, (r22 - c) / (1.0 - c)))
    if d0 >= d1 and d0 >= d2:
        d1 = math.copysign(d1, r01 + r10)
        d2 = math.copysign(d2, r02 + r20)
        if v0 < 0:
            d0, d1, d2 = -d0, -d1, -d2
    elif d1 >= d2:
        d0 = math.copysign(d0, r01 + r10)
        d2 = math.copysign(d2, r12 + r21)
        if v1 < 0:
            d0, d1, d2 = -d0, -d1, -d2
    else:
        d0 = math.copysign(d0, r02 + r20)
        d1 = math.copysign(d1, r12 + r21)
        if v2 < 0:
            d0, d1, d2 = -d0, -d1, -d2
    n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return th * d0 / n, th * d1 / n, th * d2 / n


@nb.njit(cache=True)
def so3_log_nb(R: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Rotation vector (3,) of one rotation matrix, robust near 0 and near pi."""
    out = np.empty(3)
    out[0], out[1], out[2] = so3_log_parts_nb(
        R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]
    )
    return out


@intrinsic
def _fma_intrinsic(typingctx, a, b, c):  # pragma: no cover - compiled
    """``a * b + c`` rounded once (IEEE 754 fused multiply-add; one instruction on any
    x86-64 or ARM CPU of the last decade, a correct libm call elsewhere)."""
    sig = nb.float64(nb.float64, nb.float64, nb.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        d = ir.DoubleType()
        f = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(f, args)

    return sig, codegen


#: :func:`_fma_intrinsic` as kernels call it, ``fma_nb(a, b, c)`` (numba's intrinsic
#: takes the typing context itself; typed ``Any`` for the type checker).
fma_nb: Any = _fma_intrinsic


# The small products below are the ones the step loop once left to BLAS (numba's ``@``),
# written out with the rounding of OpenBLAS's own kernels for them (a chain of fused
# multiply-adds in this order): the plans are those of the BLAS-based loop, bit for bit,
# and now the same on every CPU (OpenBLAS picks its kernel by CPU), at a tenth of the cost
# of a BLAS call for a 3x3 product.


@nb.njit(cache=True, inline="always")
def mat3_mul_into_nb(A, B, out):  # pragma: no cover - compiled
    """``out = A @ B`` for (3, 3) matrices (``out`` neither of them)."""
    for r in range(3):
        a0, a1, a2 = A[r, 0], A[r, 1], A[r, 2]
        for c in range(3):
            out[r, c] = fma_nb(a2, B[2, c], fma_nb(a1, B[1, c], a0 * B[0, c]))


@nb.njit(cache=True, inline="always")
def mat3_mul_bt_into_nb(A, B, out):  # pragma: no cover - compiled
    """``out = A @ B.T`` for (3, 3) matrices (``out`` neither of them)."""
    for r in range(3):
        a0, a1, a2 = A[r, 0], A[r, 1], A[r, 2]
        for c in range(3):
            out[r, c] = fma_nb(a2, B[c, 2], fma_nb(a1, B[c, 1], a0 * B[c, 0]))


@nb.njit(cache=True, inline="always")
def _dot3_bt(A, B, r, c):  # pragma: no cover - compiled
    return fma_nb(A[r, 2], B[c, 2], fma_nb(A[r, 1], B[c, 1], A[r, 0] * B[c, 0]))


@nb.njit(cache=True, inline="always")
def mat3_mul_bt_parts_nb(A, B):  # pragma: no cover - compiled
    """The entries of ``A @ B.T`` for (3, 3) matrices, row by row (nine numbers)."""
    return (
        _dot3_bt(A, B, 0, 0), _dot3_bt(A, B, 0, 1), _dot3_bt(A, B, 0, 2),
        _dot3_bt(A, B, 1, 0), _dot3_bt(A, B, 1, 1), _dot3_bt(A, B, 1, 2),
        _dot3_bt(A, B, 2, 0), _dot3_bt(A, B, 2, 1), _dot3_bt(A, B, 2, 2),
    )  # fmt: skip


@nb.njit(cache=True, inline="always")
def mat4_mul_into_nb(A, B, out):  # pragma: no cover - compiled
    """``out = A @ B`` for (4, 4) matrices (``out`` neither of them)."""
    for r in range(4):
        a0, a1, a2, a3 = A[r, 0], A[r, 1], A[r, 2], A[r, 3]
        for c in range(4):
            out[r, c] = fma_nb(a3, B[3, c], fma_nb(a2, B[2, c], fma_nb(a1, B[1, c], a0 * B[0, c])))


@nb.njit(cache=True, inline="always")
def mat3_vec_parts_nb(A, x, y, z):  # pragma: no cover - compiled
    """The three entries of ``A @ (x, y, z)`` for a (3, 3) matrix (OpenBLAS's matrix-vector
    kernel sums the first two products before it adds the last)."""
    return (
        fma_nb(A[0, 2], z, fma_nb(A[0, 0], x, A[0, 1] * y)),
        fma_nb(A[1, 2], z, fma_nb(A[1, 0], x, A[1, 1] * y)),
        fma_nb(A[2, 2], z, fma_nb(A[2, 0], x, A[2, 1] * y)),
    )


@nb.njit(cache=True)
def quat_from_matrix_nb(R: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """wxyz quaternion (w >= 0) of one rotation matrix (Shepperd's method)."""
    q = np.empty(4)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    if q[0] < 0:
        for i in range(4):
            q[i] = -q[i]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n
    return q


@nb.njit(cache=True)
def matrix_from_quat_nb(q: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Rotation matrix of one wxyz quaternion (normalised here)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@nb.njit(cache=True)
def quat_slerp_nb(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:  # pragma: no cover
    """Shortest-path slerp between two wxyz quaternions."""
    d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3]
    sign = 1.0
    if d < 0:
        d, sign = -d, -1.0
    out = np.empty(4)
    if d > 0.9999995:
        for i in range(4):
            out[i] = (1 - t) * q0[i] + t * sign * q1[i]
    else:
        th = math.acos(min(1.0, d))
        s0 = math.sin((1 - t) * th) / math.sin(th)
        s1 = sign * math.sin(t * th) / math.sin(th)
        for i in range(4):
            out[i] = s0 * q0[i] + s1 * q1[i]
    n = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        out[i] /= n
    return out
