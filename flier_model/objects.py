"""External objects: the ground, or a body whose motion is given as functions of time.

An object carries a frame O (its surface is the plane z_O = 0, normal +z_O) and a support
region on that surface that decides which sole corners can touch it. Its motion is the pose
X_WO(t) with the twist and acceleration of O in world axes:

    p_WO (m), R_WO, v_WO = d p_WO/dt (m/s), w_WO (rad/s, world axes),
    a_WO = d v_WO/dt (m/s^2), alpha_WO = d w_WO/dt (rad/s^2).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .spatial import cross


@dataclass(frozen=True)
class ObjectKinematics:
    """Pose, twist and acceleration of the object frame O in world, at one instant."""

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    w: np.ndarray
    a: np.ndarray
    alpha: np.ndarray

    def to_object(self, p_W: np.ndarray) -> np.ndarray:
        """World point -> coordinates in O."""
        return self.R.T @ (p_W - self.p)

    def to_world(self, p_O: np.ndarray) -> np.ndarray:
        return self.p + self.R @ p_O

    def point_velocity(self, p_W: np.ndarray) -> np.ndarray:
        """World velocity of the object's material point at world position p_W."""
        return self.v + cross(self.w, p_W - self.p)


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (Z-Y-X convention)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Inverse of rpy_to_matrix: (roll, pitch, yaw), rad."""
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


class ObjectMotion(ABC):
    """The motion of an object frame; subclasses implement `at(t)`."""

    @abstractmethod
    def at(self, t: float) -> ObjectKinematics:
        """Kinematics of the object frame at time t (s)."""

    def is_still(self) -> bool:
        return False


class StillObject(ObjectMotion):
    """An object at rest at a fixed pose (the ground by default)."""

    def __init__(self, *, position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)):
        z = np.zeros(3)
        self._k = ObjectKinematics(np.array(position, dtype=float), rpy_to_matrix(*rpy), z, z, z, z)

    def at(self, t: float) -> ObjectKinematics:
        return self._k

    def is_still(self) -> bool:
        return True


class PrescribedMotion(ObjectMotion):
    """An object whose motion is given by a function t -> ObjectKinematics.

    The caller is responsible for consistency (v = dp/dt and so on); `polynomial_motion`
    builds consistent motions.
    """

    def __init__(self, kinematics: Callable[[float], ObjectKinematics]):
        self._f = kinematics

    def at(self, t: float) -> ObjectKinematics:
        return self._f(t)


def polynomial_motion(*, position=(0, 0, 0), velocity=(0, 0, 0), acceleration=(0, 0, 0),
                      jerk=(0, 0, 0), rpy=(0.0, 0.0, 0.0), t0: float = 0.0) -> PrescribedMotion:
    """A translating object (constant orientation) with p(t) a cubic in (t - t0).

    Example: `jerk=(c, 0, 0)` ramps the horizontal acceleration as a_x = c (t - t0).
    """
    p0, v0, a0, j0 = (np.array(x, dtype=float) for x in (position, velocity, acceleration, jerk))
    R = rpy_to_matrix(*rpy)
    zero = np.zeros(3)

    def f(t: float) -> ObjectKinematics:
        s = t - t0
        return ObjectKinematics(p0 + v0 * s + a0 * s * s / 2 + j0 * s ** 3 / 6, R,
                                v0 + a0 * s + j0 * s * s / 2, zero, a0 + j0 * s, zero)

    return PrescribedMotion(f)


@dataclass(frozen=True)
class SupportRegion:
    """Where on the object's surface a sole corner can touch: the rectangle [x_min, x_max] x
    [y_min, y_max] in object coordinates (m), cut by the half plane n_x x + n_y y <= c when
    `half_plane` = (n_x, n_y, c) is given; `SupportRegion.plane()` is the whole surface."""

    x_min: float = -np.inf
    x_max: float = np.inf
    y_min: float = -np.inf
    y_max: float = np.inf
    half_plane: tuple[float, float, float] | None = None

    @classmethod
    def plane(cls) -> "SupportRegion":
        return cls()

    def contains(self, p_O: np.ndarray) -> bool:
        inside = self.x_min <= p_O[0] <= self.x_max and self.y_min <= p_O[1] <= self.y_max
        if inside and self.half_plane is not None:
            nx, ny, c = self.half_plane
            inside = nx * p_O[0] + ny * p_O[1] <= c
        return bool(inside)


@dataclass(frozen=True)
class Wall:
    """A further surface of the object, met by the soft contact only (a wall a ladder leans on,
    a bulkhead): the plane through `point` with unit outward `normal` (object coordinates, m),
    the whole plane [choice, as for the support surface], with its own Coulomb coefficient
    (None: the soft law's)."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    friction: float | None = None

    def __post_init__(self):
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or abs(np.linalg.norm(n) - 1.0) > 1e-12:
            raise ValueError(f"wall normal must be a unit 3-vector, got {self.normal}")
        if self.friction is not None and not self.friction >= 0:
            raise ValueError(f"wall friction must be >= 0, got {self.friction}")


@dataclass(frozen=True)
class ContactObject:
    """An object the flier can touch: its motion, its support region and its walls."""

    motion: ObjectMotion
    support: SupportRegion = SupportRegion()
    walls: tuple[Wall, ...] = ()

    @classmethod
    def ground(cls) -> "ContactObject":
        return cls(StillObject())


def _so3_left_jacobian_terms(theta: float):
    """a, b of J_l = I + a [phi]x + b [phi]x^2 and their derivatives da/dtheta, db/dtheta."""
    if theta < 1e-4:
        t2 = theta * theta
        return 0.5 - t2 / 24, 1 / 6 - t2 / 120, -theta / 12, -theta / 60
    s, c = np.sin(theta), np.cos(theta)
    a = (1 - c) / theta ** 2
    b = (theta - s) / theta ** 3
    da = (theta * s - 2 * (1 - c)) / theta ** 3
    db = (theta * (1 - c) - 3 * (theta - s)) / theta ** 4
    return a, b, da, db


def _skew(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


class SecondOrderHold(ObjectMotion):
    """The motion of an object over one communication step from its state at t0.

    Position: p(t) = p0 + v0 s + a0 s^2 / 2 + j0 s^3 / 6, s = t - t0. Orientation: R(t) =
    exp([phi(s)]x) R0 with phi(s) = w0 s + alpha0 s^2 / 2 + zeta0 s^3 / 6 (world axes). The
    jerks j0, zeta0 are zero unless given (a third-order hold: CoSimFlier's `platform.hold` = 3
    estimates them from the last two samples). The angular velocity and acceleration are the
    exact derivatives of that R(t) (w = J_l(phi) phi_dot and its derivative), so pose, twist and
    acceleration are consistent to round-off, as the contact constraints need; at s = 0 they
    equal the inputs.
    """

    def __init__(self, t0: float, position, rpy, velocity, angular_velocity, acceleration, angular_acceleration,
                 jerk=(0.0, 0.0, 0.0), angular_jerk=(0.0, 0.0, 0.0)):
        self.t0 = float(t0)
        self.p0, self.v0, self.a0 = (np.array(x, dtype=float) for x in (position, velocity, acceleration))
        self.w0, self.alpha0 = np.array(angular_velocity, dtype=float), np.array(angular_acceleration, dtype=float)
        self.j0, self.zeta0 = np.array(jerk, dtype=float), np.array(angular_jerk, dtype=float)
        self.R0 = rpy_to_matrix(*rpy)
        self._still = not (self.v0.any() or self.a0.any() or self.w0.any() or self.alpha0.any() or self.j0.any()
                           or self.zeta0.any())  # asked every step
        # the kinematics last asked for: the same instant is asked for many times (the dynamics,
        # the kernel, the events), and a still hold's are constant (what the formulas give to
        # the bit at every s: the identity times R0, p0 plus zeros)
        zero = np.zeros(3)
        self._last = (None, ObjectKinematics(self.p0, self.R0, zero, zero, zero, zero)) if self.is_still() else None

    def at(self, t: float) -> ObjectKinematics:
        last = self._last
        if last is not None and (last[0] is None or last[0] == t):
            return last[1]
        kin = self._at(t)
        self._last = (t, kin)
        return kin

    def _at(self, t: float) -> ObjectKinematics:
        s = t - self.t0
        # the jerk terms add exact zeros to a second-order hold's: the same numbers to the bit
        phi = self.w0 * s + 0.5 * self.alpha0 * s * s + self.zeta0 * (s * s * s / 6)
        dphi = self.w0 + self.alpha0 * s + self.zeta0 * (0.5 * s * s)
        ddphi = self.alpha0 + self.zeta0 * s
        theta = float(np.linalg.norm(phi))
        a, b, da, db = _so3_left_jacobian_terms(theta)
        P, dP = _skew(phi), _skew(dphi)
        J = np.eye(3) + a * P + b * P @ P
        dtheta = float(phi @ dphi / theta) if theta > 0 else 0.0
        dJ = da * dtheta * P + a * dP + db * dtheta * P @ P + b * (dP @ P + P @ dP)
        w = J @ dphi
        alpha = dJ @ dphi + J @ ddphi
        R = _exp_so3(phi) @ self.R0
        return ObjectKinematics(self.p0 + self.v0 * s + 0.5 * self.a0 * s * s + self.j0 * (s * s * s / 6), R,
                                self.v0 + self.a0 * s + self.j0 * (0.5 * s * s), w, self.a0 + self.j0 * s, alpha)

    def is_still(self) -> bool:
        return self._still


def _exp_so3(phi: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(phi))
    P = _skew(phi)
    if theta < 1e-8:
        return np.eye(3) + P + 0.5 * P @ P
    return np.eye(3) + np.sin(theta) / theta * P + (1 - np.cos(theta)) / theta ** 2 * P @ P
