"""Rigid transforms shared by the real drivers, their fakes and the hand-eye calibration.

Poses travel as 4x4 homogeneous matrices inside ltdom and as UR pose vectors (x, y, z, rx, ry, rz: a
position in metres and a rotation vector in radians) at the robot boundary. Every function is pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hardware.arm.base import Pose, wrap_deg

# Fingertip frame H at yaw 0, theta 0 in world axes: alpha = +x, beta = -y, gamma = -z (hardware.arm.base).
_H0 = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def rotvec_to_matrix(rv: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (axis * angle, radians) -> 3x3 rotation matrix."""
    v = np.asarray(rv, dtype=np.float64).reshape(3)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def matrix_to_rotvec(r: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix -> rotation vector, robust near 0 and pi."""
    m = np.asarray(r, dtype=np.float64).reshape(3, 3)
    cos = float(np.clip((np.trace(m) - 1.0) / 2.0, -1.0, 1.0))
    angle = math.acos(cos)
    if angle < 1e-9:
        return np.zeros(3)
    if math.pi - angle < 1e-6:
        # axis from the largest diagonal term of (R + I) / 2 = k k^T
        b = (m + np.eye(3)) / 2.0
        i = int(np.argmax(np.diag(b)))
        k = b[:, i] / math.sqrt(max(b[i, i], 1e-12))
        return k / np.linalg.norm(k) * angle
    axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / (2.0 * math.sin(angle))
    return axis * angle


def rot_x(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform(r: np.ndarray, t: Sequence[float] | np.ndarray) -> np.ndarray:
    """4x4 from a rotation matrix and a translation."""
    out = np.eye(4)
    out[:3, :3] = np.asarray(r, dtype=np.float64).reshape(3, 3)
    out[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return out


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    r, p = t[:3, :3], t[:3, 3]
    return transform(r.T, -r.T @ p)


def ur_to_matrix(pose: Sequence[float] | np.ndarray) -> np.ndarray:
    """UR pose vector (x, y, z, rx, ry, rz) -> 4x4."""
    v = np.asarray(pose, dtype=np.float64).reshape(6)
    return transform(rotvec_to_matrix(v[3:]), v[:3])


def matrix_to_ur(t: np.ndarray) -> list[float]:
    """4x4 -> UR pose vector, as the plain list ur_rtde expects."""
    return [float(x) for x in np.concatenate([t[:3, 3], matrix_to_rotvec(t[:3, :3])])]


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """World pose of the fingertip frame H (columns alpha, beta, gamma) as a 4x4 in W.

    R = Rz(yaw) @ H0 @ Ry(theta): the tilt turns about H's own beta axis (its y), so a positive theta lifts
    the thumb side and lowers the index side, as hardware.arm.base defines.
    """
    r = rot_z(pose.yaw_deg) @ _H0 @ rot_y(pose.theta_deg)
    return transform(r, pose.xyz)


def matrix_to_pose(t: np.ndarray) -> Pose:
    """Inverse of pose_to_matrix for a frame whose gamma axis stays in the beta-gamma plane of the tilt."""
    r = t[:3, :3]
    alpha = r[:, 0]
    yaw = math.degrees(math.atan2(alpha[1], alpha[0]))
    theta = math.degrees(math.atan2(alpha[2], math.hypot(alpha[0], alpha[1])))
    return Pose.at(t[:3, 3], wrap_deg(yaw), theta)


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle of the rotation taking a to b (3x3 or 4x4), degrees."""
    ra, rb = np.asarray(a)[:3, :3], np.asarray(b)[:3, :3]
    return math.degrees(float(np.linalg.norm(matrix_to_rotvec(ra.T @ rb))))


def is_rotation(r: np.ndarray, tol: float = 1e-3) -> bool:
    """Orthonormal with determinant +1, within tol."""
    m = np.asarray(r, dtype=np.float64)
    return (
        m.shape == (3, 3)
        and bool(np.allclose(m @ m.T, np.eye(3), atol=tol))
        and abs(np.linalg.det(m) - 1) < tol
    )
