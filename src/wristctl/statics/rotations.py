"""Rotation utilities on numpy arrays (quaternions scalar first, see README Conventions).

Pure functions; ``np.asarray`` at the boundary; a :class:`ValueError` names the shape
or value received.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
_EYE3 = np.eye(3)


def cross_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise ``a × b`` of two arrays of one shape (…, 3), over the last axis.

    ``np.cross``'s products and differences in its order (the same floats), without
    its axis handling, which costs several times the arithmetic on a few rows (the
    numpy reference solve forms the elements' length gradients and the contacts'
    derivatives with it every step).
    """
    out = np.empty_like(a)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrices ``[v]×`` of vectors ``v``, shape ``(..., 3)`` → ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"skew expects vectors of shape (..., 3), got {v.shape}")
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def matrix_from_rotation_vector(phi: ArrayLike) -> FloatArray:
    """Rodrigues' formula: rotation matrices ``exp([φ]×)`` of rotation vectors [rad].

    Parameters
    ----------
    phi : array_like, shape (..., 3)
        Rotation vectors (axis times angle) [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    phi = np.asarray(phi, dtype=float)
    if phi.shape[-1:] != (3,):
        raise ValueError(f"rotation vectors must have shape (..., 3), got {phi.shape}")
    theta = np.sqrt(np.einsum("...i,...i->...", phi, phi))
    # sin θ/θ and (1 − cos θ)/θ² = ½ (sin(θ/2)/(θ/2))² through np.sinc, which stays
    # exact as θ → 0 where the textbook quotients cancel.
    a = np.sinc(theta / np.pi)[..., None, None]
    b = 0.5 * np.sinc(theta / (2.0 * np.pi))[..., None, None] ** 2
    k = skew(phi)
    return _EYE3 + a * k + b * (k @ k)


def matrix_from_quaternion(q: ArrayLike) -> FloatArray:
    """Rotation matrices of unit quaternions ``(w, x, y, z)``: ``(..., 4)`` → ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4) as (w, x, y, z), got {q.shape}")
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quaternion_from_matrix(R: ArrayLike) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` with ``w ≥ 0`` of one rotation matrix.

    Uses Shepperd's method (largest diagonal pivot) for accuracy at every angle.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"expected one 3x3 rotation matrix, got shape {R.shape}")
    R = R.tolist()  # plain floats: numpy scalar indexing and argmax cost more than the maths
    tr = R[0][0] + R[1][1] + R[2][2]
    pivots = (tr, R[0][0], R[1][1], R[2][2])
    i = 0
    for j in (1, 2, 3):
        if pivots[j] > pivots[i]:  # the first largest, as np.argmax
            i = j
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s,
             (R[1][0] - R[0][1]) / s]
    elif i == 1:
        s = 2.0 * math.sqrt(1.0 + R[0][0] - R[1][1] - R[2][2])
        q = [(R[2][1] - R[1][2]) / s, 0.25 * s, (R[0][1] + R[1][0]) / s,
             (R[0][2] + R[2][0]) / s]
    elif i == 2:
        s = 2.0 * math.sqrt(1.0 + R[1][1] - R[0][0] - R[2][2])
        q = [(R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, 0.25 * s,
             (R[1][2] + R[2][1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2][2] - R[0][0] - R[1][1])
        q = [(R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s,
             0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0 else qa


def quaternions_from_matrices(R: ArrayLike) -> FloatArray:
    """:func:`quaternion_from_matrix` of many rotation matrices, shape (n, 3, 3) →
    (n, 4), vectorised (the same pivot choice and formulas per matrix).
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    r00, r11, r22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = r00 + r11 + r22
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    pivot = np.argmax(np.stack((tr, r00, r11, r22), axis=1), axis=1)
    q = np.empty((R.shape[0], 4))
    with np.errstate(invalid="ignore", divide="ignore"):
        s = 2.0 * np.sqrt(1.0 + tr)
        cand = [np.stack((0.25 * s, d21 / s, d02 / s, d10 / s), axis=1)]
        s = 2.0 * np.sqrt(1.0 + r00 - r11 - r22)
        cand.append(np.stack((d21 / s, 0.25 * s, s01 / s, s02 / s), axis=1))
        s = 2.0 * np.sqrt(1.0 + r11 - r00 - r22)
        cand.append(np.stack((d02 / s, s01 / s, 0.25 * s, s12 / s), axis=1))
        s = 2.0 * np.sqrt(1.0 + r22 - r00 - r11)
        cand.append(np.stack((d10 / s, s02 / s, s12 / s, 0.25 * s), axis=1))
    for i in range(4):
        sel = pivot == i
        q[sel] = cand[i][sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0.0, -q, q)


USER_QUATERNION_NORM_TOLERANCE = 1e-3
"""Largest ``|‖q‖ − 1|`` accepted (and normalised away) in a quaternion a user typed or
measured: four printed decimals, or a motion-capture export, are not exactly unit."""


def normalize_quaternion(q: ArrayLike, *, atol: float = 1e-6) -> FloatArray:
    """Validate a unit quaternion ``(w, x, y, z)`` and return it renormalised with ``w ≥ 0``.

    Raises
    ------
    ValueError
        Wrong shape, non-finite, zero, or norm further than ``atol`` from 1.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"a quaternion has 4 components (w, x, y, z), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"quaternion must be finite, got {q.tolist()}")
    n = float(np.linalg.norm(q))
    if n == 0.0:
        raise ValueError("quaternion is zero; a rotation needs a unit quaternion (w, x, y, z)")
    if abs(n - 1.0) > atol:
        raise ValueError(f"quaternion must have unit norm (|n - 1| <= {atol}), got norm {n:.9g}")
    q = q / n
    return -q if q[0] < 0 else q


def swing_twist(q: ArrayLike) -> tuple[FloatArray, float]:
    """Split a unit quaternion into a tilt (swing about an x–y axis) and a twist about z.

    ``q = swing ⊗ twist`` where ``twist`` rotates about the body z axis.

    Parameters
    ----------
    q : array_like, shape (4,)
        Unit quaternion ``(w, x, y, z)``.

    Returns
    -------
    tilt_vector : ndarray, shape (2,)
        ``(rx, ry)``: the swing's rotation vector [rad] (its z component is zero).
    twist : float
        Signed twist angle about z [rad], in (−π, π].
    """
    q = np.asarray(q, dtype=float)
    w, z = q[0], q[3]
    tw_norm = np.hypot(w, z)
    if tw_norm < 1e-12:  # swing of exactly π: twist undefined, take zero
        twist_q = np.array([1.0, 0.0, 0.0, 0.0])
    else:
        twist_q = np.array([w, 0.0, 0.0, z]) / tw_norm
    twist = 2.0 * np.arctan2(twist_q[3], twist_q[0])
    twist = (twist + np.pi) % (2 * np.pi) - np.pi
    # swing = q ⊗ conj(twist)
    sw = quaternion_multiply(q, twist_q * np.array([1.0, -1.0, -1.0, -1.0]))
    if sw[0] < 0:
        sw = -sw
    s = np.linalg.norm(sw[1:3])
    angle = 2.0 * np.arctan2(s, sw[0])
    tilt = np.zeros(2) if s < 1e-15 else sw[1:3] / s * angle
    return tilt, float(twist)


def quaternion_from_tilt(rx: float, ry: float) -> FloatArray:
    """Twist-free quaternion ``(w, x, y, z)`` of the tilt rotation vector ``(rx, ry, 0)`` [rad]."""
    theta = float(np.hypot(rx, ry))
    if theta < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    s = np.sin(theta / 2.0) / theta
    return np.array([np.cos(theta / 2.0), rx * s, ry * s, 0.0])


def quaternion_multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p ⊗ q`` of quaternions ``(w, x, y, z)``."""
    pw, px, py, pz = np.asarray(p, dtype=float)
    qw, qx, qy, qz = np.asarray(q, dtype=float)
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def angle_between(p: ArrayLike, q: ArrayLike) -> float:
    """Rotation angle [rad] between two unit quaternions, in [0, π]."""
    d = abs(float(np.dot(np.asarray(p, dtype=float), np.asarray(q, dtype=float))))
    return 2.0 * float(np.arccos(min(1.0, d)))


def rotate_quaternion(phi: ArrayLike, q: ArrayLike) -> FloatArray:
    """``exp(φ) ⊗ q``: unit quaternion ``q`` turned by the world-frame rotation vector φ.

    Plain float arithmetic (the control tick calls this; numpy's per-call overhead
    would dominate).

    Parameters
    ----------
    phi : array_like, shape (3,)
        Rotation vector [rad].
    q : array_like, shape (4,)
        Unit quaternion (w, x, y, z).

    Returns
    -------
    ndarray, shape (4,)
        With w ≥ 0; ``q`` itself when ``|φ| < 1e-12``.
    """
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])  # type: ignore[index]
    if math.sqrt(x * x + y * y + z * z) < 1e-12:
        return q  # type: ignore[return-value]
    w2, x2, y2, z2 = (float(q[0]), float(q[1]), float(q[2]),  # type: ignore[index]
                      float(q[3]))  # type: ignore[index]
    return np.array(rotate_quaternion_floats(x, y, z, (w2, x2, y2, z2)))


def mean_quaternion(q: ArrayLike) -> FloatArray:
    """Mean of nearby unit quaternions (sign-aligned to the first, renormalised).

    Parameters
    ----------
    q : array_like, shape (n, 4)
        Unit quaternions (w, x, y, z), n ≥ 1, all within a quarter turn of each other.

    Returns
    -------
    ndarray, shape (4,)
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4 or q.shape[0] == 0:
        raise ValueError(f"expected quaternions of shape (n, 4), n ≥ 1, got {q.shape}")
    signs = np.where(q @ q[0] < 0.0, -1.0, 1.0)
    m = (q * signs[:, None]).mean(axis=0)
    return m / np.linalg.norm(m)


def rotation_vectors_from_quaternions(q: FloatArray) -> FloatArray:
    """Rotation vectors [rad] of unit quaternions ``(w, x, y, z)``, row-wise.

    Parameters
    ----------
    q : ndarray, shape (n, 4)

    Returns
    -------
    ndarray, shape (n, 3)
        Axis times angle, angle in [0, π] (the sign of ``q`` is chosen with w ≥ 0).
    """
    q = np.where(q[:, :1] < 0.0, -q, q)
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 0])
    factor = np.where(s > 1e-15, angle / np.maximum(s, 1e-300), 2.0)
    return q[:, 1:] * factor[:, None]


def quaternions_multiply(p: FloatArray, q: FloatArray) -> FloatArray:
    """Row-wise Hamilton products ``p ⊗ q`` (the formula of :func:`quaternion_multiply`).

    Parameters
    ----------
    p, q : ndarray, shape (n, 4)

    Returns
    -------
    ndarray, shape (n, 4)
    """
    pw, px, py, pz = p.T
    qw, qx, qy, qz = q.T
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=1)


def small_rotation_matrix(x: float, y: float, z: float) -> list[list[float]]:
    """``exp([φ]×)`` for one rotation vector ``φ = (x, y, z)`` [rad], in plain floats.

    The solver's per-step update of a few bodies, where per-call numpy overhead would
    dominate; :func:`matrix_from_rotation_vector` is the vectorised equivalent.

    Returns
    -------
    list of 3 lists of 3 floats
        The rotation matrix, row by row.
    """
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:  # series to O(θ⁴) is exact to rounding below θ = 1e-4
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
        b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    return [
        [1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z],
        [a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z],
        [-a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)],
    ]


# ------------------------------------------------------------------ palm tilt
#: Step of the central differences in :func:`tilt_from_rotation_jacobian` [rad].
_TILT_FD_STEP_RAD = 1e-7


def tilt_from_rotation_jacobian(quaternion: ArrayLike) -> FloatArray:
    """∂(rx, ry, twist)/∂φ for a world-frame rotation increment φ of the palm.

    The palm's rotation moves as ``R ← exp([δφ]×) R`` (world-frame increments, the
    convention of :attr:`EquilibriumResult.state_sensitivity`).  Central differences of
    :func:`swing_twist`, exact to ~1e-9.

    Returns
    -------
    ndarray, shape (3, 3)
        Rows ``rx, ry`` [rad/rad] and twist [rad/rad]; columns ``φx, φy, φz``.
    """
    q = np.asarray(quaternion, dtype=float)
    h = _TILT_FD_STEP_RAD
    J = np.empty((3, 3))
    for k in range(3):
        dq = np.zeros(4)
        dq[0] = np.cos(h / 2.0)
        dq[1 + k] = np.sin(h / 2.0)
        tp, wp = swing_twist(quaternion_multiply(dq, q))
        dq[1 + k] = -dq[1 + k]
        tm, wm = swing_twist(quaternion_multiply(dq, q))
        J[:2, k] = (tp - tm) / (2.0 * h)
        J[2, k] = (wp - wm) / (2.0 * h)
    return J


def tilt_of_rotation(R: FloatArray) -> tuple[float, float]:
    """The tilt ``(rx, ry)`` [rad] of a rotation matrix, in closed form.

    The swing of :func:`swing_twist` is the shortest
    rotation taking the z axis to ``b = R e_z`` (the twist leaves ``e_z`` alone), so its
    rotation vector is ``θ (e_z × b)/|e_z × b|`` with ``θ = atan2(|e_z × b|, b_z)``.  Plain
    float arithmetic on the third column only: the inverse kinematics evaluates this
    for every statics solve.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Body-to-world rotation.

    Returns
    -------
    rx, ry : float
        [rad]; ``(0, 0)`` when the z axis is not tilted.
    """
    bx, by, bz = float(R[0, 2]), float(R[1, 2]), float(R[2, 2])
    s = math.hypot(bx, by)
    if s < 1e-15:
        return 0.0, 0.0
    g = math.atan2(s, bz) / s
    return -by * g, bx * g


def tilt_rotation_jacobian(R: FloatArray) -> FloatArray:
    """∂(rx, ry)/∂φ of :func:`tilt_of_rotation` for a world-frame rotation increment φ.

    ``R ← exp([δφ]×) R`` moves ``b = R e_z`` by ``δb = δφ × b``; the derivative of the
    closed form through it (the same derivative as the central differences of
    :func:`tilt_from_rotation_jacobian`, without their rounding).

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Body-to-world rotation of the palm.

    Returns
    -------
    ndarray, shape (2, 3)
        [rad/rad]; columns ``φx, φy, φz``.
    """
    bx, by, bz = float(R[0, 2]), float(R[1, 2]), float(R[2, 2])
    s2 = bx * bx + by * by
    s = math.sqrt(s2)
    r2 = s2 + bz * bz
    if s < 1e-8:  # θ/s → 1/b_z; the ∂g/∂s term is O(s²) here
        g, gs_over_s = 1.0 / bz, 0.0
    else:
        theta = math.atan2(s, bz)
        g = theta / s
        gs_over_s = (bz / r2 - g) / s2  # (∂g/∂s)/s, g = θ/s
    gz = -1.0 / r2  # ∂g/∂b_z
    # d(rx, ry) = (−b_y, b_x) dg + g (−db_y, db_x), dg = gs_over_s (b_x db_x + b_y db_y) + gz db_z
    # ∂T/∂b, rows rx, ry:
    t00, t01, t02 = -by * gs_over_s * bx, -by * gs_over_s * by - g, -by * gz
    t10, t11, t12 = bx * gs_over_s * bx + g, bx * gs_over_s * by, bx * gz
    # ∂b/∂φ = −[b]× = [[0, b_z, −b_y], [−b_z, 0, b_x], [b_y, −b_x, 0]]
    return np.array([
        [-t01 * bz + t02 * by, t00 * bz - t02 * bx, -t00 * by + t01 * bx],
        [-t11 * bz + t12 * by, t10 * bz - t12 * bx, -t10 * by + t11 * bx],
    ])


# ------------------------------------------------------------ plain-float variants
# The control tick's copies of the functions above on Python floats: numpy's per-call
# cost on 3- and 4-element arrays exceeds their arithmetic.

#: A quaternion ``(w, x, y, z)`` as plain floats.
Quat = tuple[float, float, float, float]


def rotate_quaternion_floats(x: float, y: float, z: float, q: Quat) -> Quat:
    """:func:`rotate_quaternion` on plain floats (the control tick's form, which the
    array version wraps): ``q`` rotated by the rotation vector ``(x, y, z)`` [rad],
    with w ≥ 0, as a tuple; ``q`` itself when the rotation is below 1e-12 rad."""
    t = math.sqrt(x * x + y * y + z * z)
    if t < 1e-12:
        return q
    s = math.sin(0.5 * t) / t
    w1, x1, y1, z1 = math.cos(0.5 * t), x * s, y * s, z * s
    w2, x2, y2, z2 = q
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    out = (w, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
           w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
    return (-out[0], -out[1], -out[2], -out[3]) if w < 0 else out


def quaternion_from_tilt_floats(rx: float, ry: float) -> Quat:
    """:func:`quaternion_from_tilt` as a tuple of plain floats
    (``np.hypot`` kept for the angle; the trigonometry on floats, numpy's per-call cost
    exceeding the arithmetic)."""
    theta = float(np.hypot(rx, ry))
    if theta < 1e-15:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(theta / 2.0) / theta
    return (math.cos(theta / 2.0), rx * s, ry * s, 0.0)


def swing_twist_floats(w: float, x: float, y: float, z: float) -> tuple[Quat, float]:
    """The tilt quaternion and twist [rad] of unit quaternion ``(w, x, y, z)``, on floats.

    What ``quaternion_from_tilt(*swing_twist(q)[0])`` and ``swing_twist(q)[1]`` of
    :mod:`wristctl.statics.rotations` give (to rounding): ``q = swing ⊗ twist`` with
    the twist about the body z axis, the swing as a twist-free quaternion, ``w ≥ 0``.
    """
    tw = math.hypot(w, z)
    a, b = (1.0, 0.0) if tw < 1e-12 else (w / tw, z / tw)  # twist = (a, 0, 0, b)
    twist = (2.0 * math.atan2(b, a) + math.pi) % (2 * math.pi) - math.pi
    # swing = q ⊗ conj(twist)
    s0, s1, s2 = w * a + z * b, x * a - y * b, x * b + y * a
    if s0 < 0:
        s0, s1, s2 = -s0, -s1, -s2
    s = math.hypot(s1, s2)
    if s < 1e-15:
        return (1.0, 0.0, 0.0, 0.0), twist
    half = math.atan2(s, s0)  # half the tilt angle
    k = math.sin(half) / s
    return (math.cos(half), s1 * k, s2 * k, 0.0), twist
