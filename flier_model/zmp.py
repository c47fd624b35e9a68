"""ZMP from the multibody formula and CoP from the reactions (docs/method.md §4).

Both are points on the object's surface z_O = 0, returned as (x, y) in object coordinates.
Inertial forces are taken in the inertial (world) frame, so on a moving deck the ZMP is still
the point where the moment of gravity and inertial forces has no tangential component.

For a total force F and moment n_o about the object origin o (world axes), the point
p = o + x x_O + y y_O where the moment's components along x_O and y_O vanish is

    x = -(y_O . n_o) / (z_O . F),   y = (x_O . n_o) / (z_O . F).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .dynamics import Evaluation
from .model import FlierModel
from .objects import ObjectKinematics
from .spatial import cross


def point_of_zero_tangential_moment(force: np.ndarray, moment_o: np.ndarray, obj: ObjectKinematics) -> np.ndarray:
    xO, yO, zO = obj.R.T
    fz = zO @ force
    if abs(fz) < 1e-12:
        return np.full(2, np.nan)
    return np.array([-(yO @ moment_o) / fz, (xO @ moment_o) / fz])


def multibody_gravito_inertial_wrench(model: FlierModel, data: pin.Data, q, v, a, point: np.ndarray):
    """F = sum m_i (p_ddot_i - g) and n(point) = sum (p_i - point) x m_i (p_ddot_i - g)
    + sum (I_i w_dot_i + w_i x I_i w_i), over every link of the flier, world axes.

    For a floating base that sum is what Pinocchio's RNEA asks of the free-flyer joint (its
    first six torques: the force and the moment about the basic body's origin, body axes), in
    C++ and 100 times faster than the link-by-link sum `gravito_inertial_wrench` (which a test
    holds it to, and which the fixed-base Sec. 6 verification uses)."""
    tau = pin.rnea(model.pin_model, data, q, v, a)
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()  # the basic body's, from q (x, y, z, w)
    F = R @ tau[:3]
    return F, R @ tau[3:6] + cross(q[:3] - point, F)


def gravito_inertial_wrench(pm: pin.Model, data: pin.Data, q, v, a, point: np.ndarray, *,
                            include_universe: bool = False):
    """The gravito-inertial wrench of any Pinocchio model's links (docs/method.md §4), world axes.
    include_universe: also count the bodies fixed to the universe (a fixed-base model's root)."""
    pin.forwardKinematics(pm, data, q, v, a)
    g = pm.gravity.linear
    F = np.zeros(3)
    n = np.zeros(3)
    for jid in range(0 if include_universe else 1, pm.njoints):
        inertia = pm.inertias[jid]
        if inertia.mass == 0.0:
            continue
        oMi = data.oMi[jid]
        R = oMi.rotation
        vel, acc = data.v[jid], data.a[jid]  # spatial, joint frame
        r = inertia.lever
        w, w_dot = vel.angular, acc.angular
        # classical acceleration of the link's mass centre, joint-frame axes
        acc_com = acc.linear + cross(w_dot, r) + cross(w, vel.linear + cross(w, r))
        p_i = oMi.act(r)
        f_i = inertia.mass * (R @ acc_com - g)
        I_c = inertia.inertia  # about the mass centre, joint-frame axes
        w_W, w_dot_W = R @ w, R @ w_dot
        I_W = R @ I_c @ R.T
        F += f_i
        n += cross(p_i - point, f_i) + I_W @ w_dot_W + cross(w_W, I_W @ w_W)
    return F, n


def zmp(model: FlierModel, data: pin.Data, ev: Evaluation) -> np.ndarray:
    """ZMP (x, y) in object coordinates from the multibody formula, using ev's accelerations."""
    F, n = multibody_gravito_inertial_wrench(model, data, ev.q, ev.v, ev.a, ev.obj.p)
    return point_of_zero_tangential_moment(F, n, ev.obj)


def total_reaction(ev: Evaluation, point: np.ndarray):
    """Sum of all reactions on the flier (rigid soles and soft contacts): force and moment
    about `point`, world axes."""
    f, m = np.zeros(3), np.zeros(3)
    for fk, r in zip(ev.feet, ev.reactions):
        if r is None:
            continue
        f += r.force
        m += r.torque + cross(fk.p_center - point, r.force)
    if ev.soft is not None:
        f += ev.soft.force
        m += ev.soft.torque + cross(ev.obj.p - point, ev.soft.force)
    return f, m


def reaction_at_object(ev: Evaluation):
    """total_reaction about the object's origin, kept on the evaluation: the CoP and the FMU's
    platform wrench both need it."""
    kept = ev.__dict__.get("_reaction_at_object")  # not getattr: a kernel evaluation would fall back to Python
    if kept is None:
        kept = ev.__dict__["_reaction_at_object"] = total_reaction(ev, ev.obj.p)
    return kept


def cop(ev: Evaluation) -> np.ndarray:
    """CoP (x, y) in object coordinates from the reaction wrenches (nan in flight)."""
    f, m = reaction_at_object(ev)
    return point_of_zero_tangential_moment(f, m, ev.obj)
