"""Contacts by functional coordinates (docs/method.md §2, eqs. 8-17).

For a sole touching the object, the touching corners decide the contact character:

    corners touching   character     m   restricted coordinates s^c
    1                  CORNER        3   the corner's position in O (x, y, z)
    2 adjacent         EDGE          5   the edge midpoint's position in O (3) and the two
                                         rotations normal to the edge: about n x e and n
    3 or 4             FULL          6   the sole centre's position in O (3) and the three
                                         rotations (sole axes)

Translational rows are in object axes O (so row 3 is the normal gap and its reaction the
normal force), rotational rows in sole axes S. With the object's motion (p_WO, R_WO, v, w,
a, alpha) the relative velocity and acceleration of a foot point P at d = p_WP - p_WO are

    s_dot_t = R_WO^T (v_P - v - w x d)
    s_ddot_t = R_WO^T (a_P - a - alpha x d - 2 w x u - w x (w x d)),  u = v_P - v - w x d
    s_dot_r = R_WS^T (w_L - w)
    s_ddot_r = R_WS^T (w_dot_L - alpha + w_L x w)

with v_P = J_v Q_dot, a_P = J_v Q_ddot + drift (Pinocchio's frame Jacobian and classical
acceleration), which gives J^c and A^c of (13) including the object's motion.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np
import pinocchio as pin

from .model import FlierModel
from .objects import ObjectKinematics
from .spatial import cross

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Character(IntEnum):
    """Contact character of one sole; the integer codes are the FMU's `*.contact` output."""

    NONE = 0
    FULL = 1
    EDGE = 2
    CORNER = 3

    @property
    def m(self) -> int:
        return {0: 0, 1: 6, 2: 5, 3: 3}[int(self)]


def character_of(corners: frozenset[int]) -> Character:
    if not corners:
        return Character.NONE
    if len(corners) == 1:
        return Character.CORNER
    if len(corners) == 2 and sorted(corners) not in ([0, 2], [1, 3]):
        return Character.EDGE
    return Character.FULL


@dataclass(frozen=True)
class SoleContact:
    """The contact of one sole: touching corners and the anchor of its restricted coordinates.

    anchor_p: the constraint point's position in O when the contact began (m).
    anchor_R: R_OS, sole orientation relative to O when the contact began.
    """

    corners: frozenset[int]
    anchor_p: np.ndarray
    anchor_R: np.ndarray
    slip: tuple[float, ...] | None = None  # None: sticking; else the unit slip direction (friction.py)

    @property
    def character(self) -> Character:
        return character_of(self.corners)

    def edge_corners(self) -> tuple[int, int]:
        """(a, b) of an EDGE contact, the edge running from corner a to corner b."""
        a, b = sorted(self.corners)
        return (3, 0) if (a, b) == (0, 3) else (a, b)


@dataclass
class FootKinematics:
    """Kinematic quantities of one sole at the current (q, v), world axes."""

    R_S: np.ndarray            # sole orientation R_WS
    p_center: np.ndarray       # sole centre, world
    J_center: np.ndarray       # 6 x nv, LOCAL_WORLD_ALIGNED at the sole centre
    drift_center: np.ndarray   # 6, classical acceleration at zero Q_ddot
    p_corners: np.ndarray      # 4 x 3
    J_corners: np.ndarray      # 4 x 3 x nv (linear)
    drift_corners: np.ndarray  # 4 x 3


def foot_kinematics(model: FlierModel, data: pin.Data, i: int) -> FootKinematics:
    """Needs forwardKinematics(q, v, 0), computeJointJacobians and updateFramePlacements done."""
    pm = model.pin_model
    fid = model.sole_frame_ids[i]
    J = pin.getFrameJacobian(pm, data, fid, LWA)
    drift = pin.getFrameClassicalAcceleration(pm, data, fid, LWA).vector
    pc, Jc, dc = [], [], []
    for cid in model.corner_frame_ids[i]:
        pc.append(data.oMf[cid].translation.copy())
        Jc.append(pin.getFrameJacobian(pm, data, cid, LWA)[:3])
        dc.append(pin.getFrameClassicalAcceleration(pm, data, cid, LWA).linear)
    return FootKinematics(data.oMf[fid].rotation.copy(), data.oMf[fid].translation.copy(), J, drift,
                          np.array(pc), np.array(Jc), np.array(dc))


@dataclass
class ConstraintRows:
    """The m restricted coordinates of one sole contact: s^c (as a position error from the
    anchor), s_dot^c = J Q_dot + (object terms), and s_ddot^c = J Q_ddot + A."""

    J: np.ndarray       # m x nv
    A: np.ndarray       # m
    s: np.ndarray       # m, position error from the anchor (m, rad)
    s_dot: np.ndarray   # m
    p_point: np.ndarray  # the constraint point, world
    rot_axes: np.ndarray  # k x 3: world directions of the rotational rows (torque axes)
    # A slipping contact's rows (friction.slip_rows) keep fewer rows and carry the friction:
    force_rows: np.ndarray | None = None    # G, generalised force of each multiplier (None: J)
    expand: np.ndarray | None = None        # E, the full reaction is E F (None: F)
    full: "ConstraintRows | None" = None    # the sticking rows they were reduced from

    @property
    def G(self) -> np.ndarray:
        return self.J if self.force_rows is None else self.force_rows

    @property
    def all_rows(self) -> "ConstraintRows":
        return self if self.full is None else self.full

    def full_reaction(self, F: np.ndarray) -> np.ndarray:
        """The reaction on every row of the sticking rows (the friction included)."""
        return F if self.expand is None else self.expand @ F


def constraint_point(fk: FootKinematics, contact: SoleContact):
    """World position, linear Jacobian and drift of the contact's constraint point."""
    ch = contact.character
    if ch == Character.FULL:
        return fk.p_center, fk.J_center[:3], fk.drift_center[:3]
    idx = sorted(contact.corners) if ch == Character.CORNER else list(contact.edge_corners())
    return fk.p_corners[idx].mean(0), fk.J_corners[idx].mean(0), fk.drift_corners[idx].mean(0)


def free_axis_of_edge(contact: SoleContact) -> int:
    """The sole axis (0: x, 1: y) an EDGE contact rotates about. The front (0-1) and rear (2-3)
    edges run along the sole's y axis, the side edges along x."""
    return 1 if contact.edge_corners() in ((0, 1), (2, 3)) else 0


def rotational_axes_in_sole(contact: SoleContact) -> np.ndarray:
    """Rows of the sole-axes rotations that are restricted (k x 3 in sole axes)."""
    ch = contact.character
    if ch == Character.FULL:
        return np.eye(3)
    if ch == Character.CORNER:
        return np.zeros((0, 3))
    free = free_axis_of_edge(contact)
    return np.eye(3)[[k for k in range(3) if k != free]]


def constraint_rows(fk: FootKinematics, contact: SoleContact, obj: ObjectKinematics,
                    v: np.ndarray) -> ConstraintRows:
    """J^c, A^c, s^c and s_dot^c of one sole contact (translations in O axes; rotations in sole
    axes S for a FULL contact, about n x e and n for an EDGE contact, see _edge_rows)."""
    p, Jv, ap = constraint_point(fk, contact)
    RO = obj.R
    d = p - obj.p
    vP = Jv @ v
    u = vP - obj.v - cross(obj.w, d)
    J_t = RO.T @ Jv
    A_t = RO.T @ (ap - obj.a - cross(obj.alpha, d) - 2 * cross(obj.w, u) - cross(obj.w, cross(obj.w, d)))
    s_t = RO.T @ d - contact.anchor_p
    sdot_t = RO.T @ u
    sel = rotational_axes_in_sole(contact)
    if len(sel) == 0:
        return ConstraintRows(J_t, A_t, s_t, sdot_t, p, np.zeros((0, 3)))
    RS = fk.R_S
    Jw = fk.J_center[3:]
    wL = Jw @ v
    if contact.character == Character.EDGE:
        return _edge_rows(contact, fk, obj, wL, J_t, A_t, s_t, sdot_t, p)
    J_r = sel @ RS.T @ Jw
    A_r = sel @ RS.T @ (fk.drift_center[3:] - obj.alpha + cross(wL, obj.w))
    sdot_r = sel @ RS.T @ (wL - obj.w)
    R_rel = RO.T @ RS
    if contact.slip is None:
        s_r = pin.log3(contact.anchor_R.T @ R_rel)
    else:  # slipping: the sole may turn about its normal; only its tilt from the anchor counts
        e_z = np.array([0.0, 0.0, 1.0])
        s_r = R_rel.T @ cross(contact.anchor_R @ e_z, R_rel @ e_z)
    return ConstraintRows(np.vstack([J_t, J_r]), np.concatenate([A_t, A_r]), np.concatenate([s_t, s_r]),
                          np.concatenate([sdot_t, sdot_r]), p, (RS @ sel.T).T)


def _edge_rows(contact, fk, obj, wL, J_t, A_t, s_t, sdot_t, p) -> ConstraintRows:
    """The rows of an EDGE contact: its midpoint's translation (O axes) and the rotations about
    a1 = n x e (tilting the edge out of the surface) and a2 = n (turning it in the surface),
    world axes, n the surface normal and e the edge's direction: the two directions normal to
    the edge, so that the rotation about a2 is the torsion a slipping edge is free to make
    (friction.py) while a1 keeps the edge on the surface however far the sole has rolled about
    it. With d/dt (a . w_rel) = a . (w_dot_L - alpha) + a_dot . w_rel, a2_dot = w x n and
    a1_dot = (w x n) x e + n x (w_L x e)."""
    free_axis = free_axis_of_edge(contact)
    e_S = np.eye(3)[free_axis]
    e = fk.R_S @ e_S
    n = obj.R[:, 2]
    a1 = cross(n, e)
    a1 /= np.linalg.norm(a1)
    axes = np.array([a1, n])
    w_rel = wL - obj.w
    wn = cross(obj.w, n)
    a_dot = np.array([cross(wn, e) + cross(n, cross(wL, e)), wn])
    Jw = fk.J_center[3:]
    J_r = axes @ Jw
    A_r = axes @ (fk.drift_center[3:] - obj.alpha) + a_dot @ w_rel
    sdot_r = axes @ w_rel
    R_rel = obj.R.T @ fk.R_S
    # small-angle error of the edge direction: e_anchor x e_now (O axes), on the two axes
    s_r = axes @ (obj.R @ cross(contact.anchor_R @ e_S, R_rel @ e_S))
    return ConstraintRows(np.vstack([J_t, J_r]), np.concatenate([A_t, A_r]), np.concatenate([s_t, s_r]),
                          np.concatenate([sdot_t, sdot_r]), p, axes)


ON_SURFACE = 1e-9  # m: a constraint point this close to the surface is anchored on it


def new_contact(fk: FootKinematics, corners: frozenset[int], obj: ObjectKinematics) -> SoleContact:
    """A contact anchored at the current pose of the sole, its constraint point on the surface.

    On, not where it is: a corner touches at gap = -hysteresis (simulator.Settings), and a
    contact anchored there would hold its corners there, so that at a lift-off their touch
    functions (gap + hysteresis) would start at round-off of either sign, and a negative one
    would let the corner sink through the support unseen. Anchored on the surface (the
    projection lifts the sole by the hysteresis, 1e-12 m), released corners start at +hysteresis.
    A contact made away from the surface (more than ON_SURFACE: an imposed motion, a given
    initial contact) keeps its anchor where it is."""
    probe = SoleContact(frozenset(corners), np.zeros(3), np.eye(3))
    p, _, _ = constraint_point(fk, probe)
    anchor = obj.to_object(p)
    if abs(anchor[2]) <= ON_SURFACE:
        anchor[2] = 0.0
    return replace(probe, anchor_p=anchor, anchor_R=obj.R.T @ fk.R_S)


def whole_sole_on_surface(fk: FootKinematics, corners: frozenset[int], obj: ObjectKinematics) -> SoleContact:
    """A whole-sole contact anchored where the sole would lie flat on the surface: its centre
    on it and its axes level with it, keeping its heading (for a sole sunk into the surface on
    its soft spheres, which the projection then lifts onto the surface)."""
    contact = new_contact(fk, corners, obj)
    anchor = contact.anchor_p.copy()
    anchor[2] = 0.0
    heading = pin.rpy.matrixToRpy(contact.anchor_R)[2]
    return replace(contact, anchor_p=anchor, anchor_R=pin.rpy.rpyToMatrix(0.0, 0.0, heading))


def corner_gaps(fk: FootKinematics, obj: ObjectKinematics) -> np.ndarray:
    """Normal distance of the 4 corners above the object's surface (m)."""
    return (fk.p_corners - obj.p) @ obj.R[:, 2]


def corner_normal_accelerations(fk: FootKinematics, obj: ObjectKinematics, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Second time derivative of each corner's gap (m/s^2), for the consistency checks."""
    out = np.empty(4)
    for c in range(4):
        probe = SoleContact(frozenset([c]), np.zeros(3), np.eye(3))
        rows = constraint_rows(fk, probe, obj, v)
        out[c] = rows.J[2] @ a + rows.A[2]
    return out


def corner_normal_velocities(fk: FootKinematics, obj: ObjectKinematics, v: np.ndarray) -> np.ndarray:
    d = fk.p_corners - obj.p
    vel = np.einsum("cij,j->ci", fk.J_corners, v) - obj.v - np.cross(obj.w, d)
    return vel @ obj.R[:, 2]
