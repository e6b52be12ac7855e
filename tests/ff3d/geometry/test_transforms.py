"""SO(3)/SE(3) helpers: the batched functions against each other and the numba twins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ff3d.geometry import transforms as tf

vec3 = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)


@pytest.mark.slow
@given(vec3)
@settings(max_examples=300, deadline=None)
def test_so3_exp_log_round_trip(w: np.ndarray) -> None:
    if np.linalg.norm(w) > np.pi - 1e-6:
        w = w / np.linalg.norm(w) * (np.pi - 1e-3)
    R = tf.so3_exp(w)
    assert tf.is_rotation(R, 1e-12)
    np.testing.assert_allclose(tf.so3_log(R), w, atol=1e-9)
    np.testing.assert_allclose(tf.so3_exp_nb(w), R, atol=1e-12)
    np.testing.assert_allclose(tf.so3_log_nb(R), w, atol=1e-9)


def test_so3_log_nb_near_pi_and_zero(rng: np.random.Generator) -> None:
    for angle in (0.0, 1e-9, 1e-5, np.pi - 1e-5, np.pi - 1e-9, np.pi):
        for _ in range(20):
            axis = rng.normal(size=3)
            w = axis / np.linalg.norm(axis) * angle
            R = tf.so3_exp(w)
            got = tf.so3_exp(tf.so3_log_nb(R))
            np.testing.assert_allclose(got, R, atol=1e-9)


@pytest.mark.slow
def test_quaternions_wxyz(rng: np.random.Generator) -> None:
    R = tf.so3_exp(rng.normal(size=(50, 3)))
    q = tf.quat_from_matrix(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(tf.matrix_from_quat(q), R, atol=1e-12)
    for Ri, qi in zip(R, q):
        np.testing.assert_allclose(tf.quat_from_matrix_nb(Ri), qi, atol=1e-12)
        np.testing.assert_allclose(tf.matrix_from_quat_nb(qi), Ri, atol=1e-12)
    # wxyz: a quarter turn about z
    np.testing.assert_allclose(
        tf.quat_from_matrix(tf.so3_exp([0, 0, np.pi / 2])),
        [np.sqrt(0.5), 0, 0, np.sqrt(0.5)],
        atol=1e-12,
    )


def test_rpy_is_urdf_convention() -> None:
    # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)
    r, p, y = 0.3, -0.2, 1.1
    Rx = tf.so3_exp([r, 0, 0])
    Ry = tf.so3_exp([0, p, 0])
    Rz = tf.so3_exp([0, 0, y])
    np.testing.assert_allclose(tf.matrix_from_rpy([r, p, y]), Rz @ Ry @ Rx, atol=1e-12)
    np.testing.assert_allclose(tf.rpy_from_matrix(Rz @ Ry @ Rx), [r, p, y], atol=1e-12)


def test_se3_exp_log_invert_compose(rng: np.random.Generator) -> None:
    xi = rng.normal(size=(30, 6)) * 0.8
    T = tf.se3_exp(xi)
    np.testing.assert_allclose(tf.se3_log(T), xi, atol=1e-9)
    Ti = tf.invert(T)
    np.testing.assert_allclose(tf.compose(T, Ti), np.broadcast_to(np.eye(4), T.shape), atol=1e-12)
    p = rng.normal(size=(30, 3))
    np.testing.assert_allclose(tf.transform_points(Ti, tf.transform_points(T, p)), p, atol=1e-12)


@pytest.mark.slow
def test_slerp_and_interpolate(rng: np.random.Generator) -> None:
    R0, R1 = tf.so3_exp(rng.normal(size=(2, 3)))
    mid = tf.slerp(R0, R1, 0.5)
    # the midpoint is equally far (geodesically) from both ends
    d0 = np.linalg.norm(tf.so3_log(R0.T @ mid))
    d1 = np.linalg.norm(tf.so3_log(mid.T @ R1))
    assert d0 == pytest.approx(d1, abs=1e-12)
    np.testing.assert_allclose(tf.slerp(R0, R1, [0.0, 1.0]), [R0, R1], atol=1e-12)
    q0, q1 = tf.quat_from_matrix(np.stack([R0, R1]))
    np.testing.assert_allclose(
        tf.matrix_from_quat_nb(tf.quat_slerp_nb(q0, q1, 0.3)), tf.slerp(R0, R1, 0.3), atol=1e-12
    )
    T = tf.interpolate_pose(tf.make_pose(R0, [0, 0, 0]), tf.make_pose(R1, [1, 2, 3]), 0.25)
    np.testing.assert_allclose(T[:3, 3], [0.25, 0.5, 0.75])


def test_rotation_between() -> None:
    for a, b in [((0, 0, 1), (1, 0, 0)), ((0, 0, 1), (0, 0, -1)), ((1, 0, 0), (1, 0, 0))]:
        R = tf.rotation_between(a, b)
        np.testing.assert_allclose(R @ np.array(a, float), b, atol=1e-12)
        assert tf.is_rotation(R)


def test_shape_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match="w: expected shape"):
        tf.so3_exp([1.0, 2.0])


def test_fused_multiply_add_rounds_once() -> None:
    import numba as nb

    fma = nb.njit(lambda a, b, c: tf.fma_nb(a, b, c))
    e = 2.0**-30
    # (1 + e)(1 - e) - 1 = -e^2 exactly: lost entirely when the product is rounded first
    assert fma(1.0 + e, 1.0 - e, -1.0) == -(e * e)
    assert (1.0 + e) * (1.0 - e) - 1.0 == 0.0


@pytest.mark.slow
def test_small_products_match_numpy(rng: np.random.Generator) -> None:
    import numba as nb

    @nb.njit
    def products(A, B, C, D, w):  # type: ignore[no-untyped-def]
        out3, out3t, out4 = np.empty((3, 3)), np.empty((3, 3)), np.empty((4, 4))
        tf.mat3_mul_into_nb(A, B, out3)
        tf.mat3_mul_bt_into_nb(A, B, out3t)
        tf.mat4_mul_into_nb(C, D, out4)
        parts = np.array(tf.mat3_mul_bt_parts_nb(A, B)).reshape(3, 3)
        v = np.array(tf.mat3_vec_parts_nb(A, w[0], w[1], w[2]))
        return out3, out3t, out4, parts, v

    for _ in range(200):
        A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        C, D, w = rng.normal(size=(4, 4)), rng.normal(size=(4, 4)), rng.normal(size=3)
        out3, out3t, out4, parts, v = products(A, B, C, D, w)
        np.testing.assert_allclose(out3, A @ B, rtol=0, atol=1e-14)
        np.testing.assert_allclose(out3t, A @ B.T, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(parts, out3t)
        np.testing.assert_allclose(out4, C @ D, rtol=0, atol=1e-14)
        np.testing.assert_allclose(v, A @ w, rtol=0, atol=1e-14)


# the conversions written out (scipy.spatial is imported only when another is needed):
# equal to scipy's Rotation bit for bit, signs of zeros included

_SPECIAL = np.array(
    [0.0, -0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, 1.570796327, 2 * np.pi, 1e-9, 0.1]
)


def _special_triples() -> np.ndarray:
    return np.array(np.meshgrid(_SPECIAL, _SPECIAL, _SPECIAL)).reshape(3, -1).T


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b)))


def test_rpy_quat_matrix_equal_scipy_bit_for_bit(rng: np.random.Generator) -> None:
    from scipy.spatial.transform import Rotation

    rpy = np.concatenate([rng.uniform(-4.0, 4.0, (20_000, 3)), _special_triples()])
    assert _same_bits(tf.matrix_from_rpy(rpy), Rotation.from_euler("xyz", rpy).as_matrix())
    assert _same_bits(tf.matrix_from_rpy(rpy[7]), Rotation.from_euler("xyz", rpy[7]).as_matrix())

    q = np.concatenate([rng.normal(size=(20_000, 4)), np.eye(4), -np.eye(4), [[1e-100, 0, 0, 0]]])
    expect = Rotation.from_quat(np.roll(q, -1, axis=-1)).as_matrix()
    assert _same_bits(tf.matrix_from_quat(q), expect)

    R = np.concatenate(
        [expect, Rotation.from_euler("xyz", _special_triples()).as_matrix(),
         [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]]
    )  # fmt: skip
    want = np.roll(Rotation.from_matrix(R).as_quat(canonical=True), 1, axis=-1)
    assert _same_bits(tf.quat_from_matrix(R), want)
    assert _same_bits(tf.quat_from_matrix(R[3]), want[3])


def test_conversions_of_no_rotation_are_scipys() -> None:
    # not a rotation: scipy's nearest rotation (or its error), as before
    skewed = np.array([[1.0, 1e-9, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    from scipy.spatial.transform import Rotation

    want = np.roll(Rotation.from_matrix(skewed).as_quat(canonical=True), 1)
    assert _same_bits(tf.quat_from_matrix(skewed), want)
    with pytest.raises(ValueError, match="determinant"):
        tf.quat_from_matrix(-np.eye(3))
    with pytest.raises(ValueError, match="zero norm"):
        tf.matrix_from_quat(np.zeros(4))
    assert tf.matrix_from_rpy(np.zeros((0, 3))).shape == (0, 3, 3)
