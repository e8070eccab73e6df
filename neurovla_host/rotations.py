"""Rotations: matrices, unit quaternions (w, x, y, z) and axis-angle vectors, in numpy.

The one copy of the rotation maths of the host: the simulated arm's IK and scene
(:mod:`neurovla_host.robot_sim`), the scripted expert (:mod:`neurovla_host.expert`), the
recorder's columns (:mod:`neurovla_host.recorder`) and the dataset mapping's
``quat_wxyz_to_axis_angle`` transform (:mod:`neurovla_host.mapping`) all call it.

Conventions. A quaternion is ``(w, x, y, z)``, scalar first; the conversions return it
with ``w >= 0`` (``q`` and ``-q`` are the same rotation), so the angle of an axis-angle
vector ``v = axis * angle`` lies in ``[0, pi]``. Matrices rotate column vectors
(``p' = R p``).

The conversions are written in scalar numpy and :mod:`math` on purpose: the recorder's
numbers must not depend on MuJoCo's helpers or on numpy's vectorised kernels, whose SIMD
``arctan2`` and row norms round differently from ``math.atan2`` and a 1-d
``numpy.linalg.norm`` in the last bit. The committed sample is regenerated value for value
from them (``tests/test_recorder.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "matrix_to_quat_wxyz",
    "quat_wxyz_about_z",
    "quat_wxyz_to_axis_angle",
    "rot_z",
]

#: Below this norm of a quaternion's vector part the rotation is the identity: the axis is
#: undefined and the axis-angle vector is zero.
_IDENTITY_SIN = 1e-12


def matrix_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
    """A rotation matrix ``[3, 3]`` -> unit quaternion (w, x, y, z) with ``w >= 0``."""
    r = np.asarray(r, dtype=np.float64)
    t = np.trace(r)
    if t > 0.0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                      (r[1, 0] - r[0, 1]) / s])
    else:
        # Shepperd's method: divide by the largest diagonal term, never by one near zero.
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-300))
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _unit_quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """A unit quaternion ``[4]`` with ``w >= 0`` -> axis * angle ``[3]``.

    ``angle = 2 atan2(|xyz|, w)`` rather than ``2 arccos(w)``: ``arccos`` loses half the
    digits near the identity, where most control-step increments lie.
    """
    s = float(np.linalg.norm(q[1:]))
    if s < _IDENTITY_SIN:
        return np.zeros(3)
    return q[1:] / s * (2.0 * math.atan2(s, q[0]))


def quat_wxyz_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """``[..., 4]`` (w, x, y, z) quaternions -> ``[..., 3]`` axis * angle, angle in [0, pi].

    Each quaternion is normalised first and its sign fixed to ``w >= 0``, so that ``q`` and
    ``-q`` give the same vector; near an angle of pi the axis can still flip between frames
    (inherent to axis-angle).
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    # Row by row through the scalar conversion (module docstring: the same bits as the
    # recorder's); a few thousand rows per episode cost milliseconds.
    rows = [_unit_quat_to_axis_angle(row) for row in q.reshape(-1, 4)]
    return np.array(rows, dtype=np.float64).reshape(*q.shape[:-1], 3)


def matrix_to_axis_angle(r: np.ndarray) -> np.ndarray:
    """A rotation matrix -> axis * angle ``[3]``, angle in [0, pi]."""
    return _unit_quat_to_axis_angle(matrix_to_quat_wxyz(r))


def axis_angle_to_matrix(v: np.ndarray) -> np.ndarray:
    """Axis * angle ``[3]`` -> rotation matrix (Rodrigues)."""
    v = np.asarray(v, dtype=np.float64)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def rot_z(angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` radians about the z axis."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_wxyz_about_z(angle: float) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of ``angle`` radians about the z axis (a yaw;
    ``w >= 0`` for ``|angle| <= pi``)."""
    half = 0.5 * angle
    return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
