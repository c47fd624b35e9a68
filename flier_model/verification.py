"""The paper's Sec. 6 verification: a classical semi-inverse synthesis checked by the general model.

Classical side (written independently of the flier): a fixed-base model rooted at the support
(right) foot, built by re-rooting the humanoid's segment tree. The leg key joints q5, q6, q7,
q11, q12 follow a half-step trajectory; q3, q4, q8..q10, q13..q18 are constant; the waist joints
q1, q2 are computed so that the ZMP stays at the origin of the support foot (its sole centre):
the two conditions M_x = M_y = 0 of the gravito-inertial moment (docs/method.md §4, with link
inertias) about that point are linear in (q1'', q2''), which gives the two second-order ODEs.

General side: the synthesised motion is imposed on the flier in full-sole contact (m = 6); the
basic body's motion follows from the contact constraint (17), the reactions from the dynamics
(18), and the ZMP from the reactions. The two are exact, so the ZMP must stay at the origin
to integration accuracy.

Half-step shape [choice]: after normal human gait kinematics (Winter, *Biomechanics and Motor
Control of Human Movement*, normative sagittal angles): during single support the swing hip
flexes from about 11 deg of extension to 20 deg of flexion while the swing knee flexes to about
60 deg and extends again, and the stance knee makes a small flexion wave; the stance hip and
ankle are scaled down (3 deg instead of about 10 deg each way) so that the body's mass centre
stays near the foot, which keeps the compensating waist motion moderate. Each is a quintic smooth-step between the
end values (zero rate and acceleration at both ends) or a smooth bump 64 s^3 (1 - s)^3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from .contact import constraint_rows, new_contact
from .description import Description
from .dynamics import kinematics, mass_matrix_and_bias, wrench_from_rows
from .model import FlierModel
from .models.paper_humanoid import description as humanoid_description
from .models.paper_humanoid import paper_humanoid
from .models.paper_humanoid import soles as humanoid_soles
from .objects import ContactObject
from .simulator import configuration_rate, place_on_object
from .zmp import gravito_inertial_wrench, point_of_zero_tangential_moment

HALF_STEP = 0.5  # s, single-support duration [choice]
KEY = {4: "q5", 5: "q6", 6: "q7", 10: "q11", 11: "q12"}  # 0-based index -> joint number
CONSTANT_POSTURE = np.array([0.0, 0.0,                         # q1, q2 (initial values solved)
                             0.0, 0.12, 0.0, 0.0, 0.0, -0.12,  # right leg: hip roll over the foot
                             0.0, 0.12, 0.0, 0.0, 0.0, -0.12,  # left leg parallel
                             0.0, 0.2, 0.0, 0.2])              # arms: elbows slightly bent


def smoothstep(s):
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2, 60 * s * (1 - s) * (1 - 2 * s)


def bump(s):
    s = np.clip(s, 0.0, 1.0)
    return (64 * s ** 3 * (1 - s) ** 3, 192 * s * s * (1 - s) ** 2 * (1 - 2 * s),
            192 * s * (1 - s) * (2 - 10 * s + 10 * s * s))


# (start, end) for smooth steps, (base, peak) for bumps, rad, for the key joints
KEY_TRAJECTORIES = {4: ("step", 0.05, 0.17),   # q5 stance hip pitch: the trunk stays about upright
                    5: ("bump", 0.05, 0.15),    # q6 stance knee: mid-stance flexion wave
                    6: ("step", -0.10, -0.22),  # q7 stance ankle pitch: the shank rolls forward over the foot
                    10: ("step", 0.19, -0.35),  # q11 swing hip pitch: extended -> flexed
                    11: ("bump", 0.3, 1.05)}    # q12 swing knee: flexes to about 60 deg and back


def key_joints(t: float, T: float = HALF_STEP):
    """q, q', q'' (18 each) of the key joints at t; other entries 0."""
    q, dq, ddq = np.zeros(18), np.zeros(18), np.zeros(18)
    s = t / T
    for j, (kind, a, b) in KEY_TRAJECTORIES.items():
        f, df, ddf = (smoothstep if kind == "step" else bump)(s)
        amp = b - a
        q[j], dq[j], ddq[j] = a + amp * f, amp * df / T, amp * ddf / T ** 2
    return q, dq, ddq


def reroot(description: Description, root: str):
    """A fixed-base Pinocchio model of `description` rooted at link `root`.

    All frames are parallel in the reference posture, so every joint keeps its axis; a joint
    traversed against its original direction gets the opposite axis, which keeps its angle
    (q_new = q_old). Returns (model, order): order[k] is the original joint index of the new
    model's joint k (Pinocchio order).
    """
    segs = {s.name: s for s in description.segments}
    origin = {description.segments[0].name: np.zeros(3)}
    for j in description.joints:  # original link-frame origins in the reference posture
        origin[j.child] = origin[j.parent] + np.array(j.origin)
    edges = {}
    for k, j in enumerate(description.joints):
        edges.setdefault(j.parent, []).append((j.child, k, +1))
        edges.setdefault(j.child, []).append((j.parent, k, -1))
    model = pin.Model()
    new_origin = {root: origin[root] + np.array(segs[root].com)}
    r = segs[root]
    model.appendBodyToJoint(0, pin.Inertia(r.mass, np.zeros(3), r.inertia_about_com()), pin.SE3.Identity())
    joint_of = {root: 0}
    order = []
    stack, seen = [root], {root}
    while stack:
        link = stack.pop(0)
        for other, k, direction in edges.get(link, []):
            if other in seen:
                continue
            seen.add(other)
            j = description.joints[k]
            j_pos = origin[j.child]  # a joint sits at its original child's frame origin
            axis = np.array(j.axis, dtype=float) * direction
            jid = model.addJoint(joint_of[link], pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)),
                                 pin.SE3(np.eye(3), j_pos - new_origin[link]), j.name)
            joint_of[other] = jid
            new_origin[other] = j_pos
            seg = segs[other]
            com = origin[other] + np.array(seg.com) - j_pos
            model.appendBodyToJoint(jid, pin.Inertia(seg.mass, com, seg.inertia_about_com()), pin.SE3.Identity())
            order.append(k)
            stack.append(other)
    return model, order


@dataclass
class VerificationResult:
    """Both sides of the verification, sampled in time; ZMPs in the support foot's frame (m)."""

    t: np.ndarray
    q: np.ndarray              # (N, 18) synthesised joint angles
    zmp_classical: np.ndarray  # (N, 2) ZMP of the synthesis (fixed-base formula)
    zmp_general: np.ndarray    # (N, 2) ZMP from the flier's reactions (the general method)
    tau: np.ndarray            # (N, 18) joint torques of the general model

    @property
    def max_deviation(self) -> float:
        """Largest distance (m) of the general model's ZMP from the prescribed point."""
        return float(np.max(np.linalg.norm(self.zmp_general, axis=1)))


class SemiInverse:
    """The classical synthesis on the fixed-base model rooted at the right foot's sole centre."""

    def __init__(self):
        desc = humanoid_description()
        self.model, self.order = reroot(desc, "right_foot")
        self.data = self.model.createData()
        # the sole centre in the root (right foot) frame, which sits at the foot's mass centre
        foot = next(s for s in desc.segments if s.name == "right_foot")
        self.sole_from_root = np.array(humanoid_soles()[0].center) - np.array(foot.com)
        self.perm = np.array(self.order)  # new joint k <- old joint order[k]

    def to_new(self, x_old: np.ndarray) -> np.ndarray:
        return x_old[self.perm]

    def moment(self, q_old, dq_old, ddq_old) -> np.ndarray:
        q, v, a = self.to_new(q_old), self.to_new(dq_old), self.to_new(ddq_old)
        F, n = gravito_inertial_wrench(self.model, self.data, q, v, a, self.sole_from_root, include_universe=True)
        return F, n

    def zmp(self, q_old, dq_old, ddq_old) -> np.ndarray:
        F, n = self.moment(q_old, dq_old, ddq_old)
        return np.array([-n[1] / F[2], n[0] / F[2]])

    def waist_accelerations(self, q_old, dq_old, ddq_old) -> np.ndarray:
        """q1'', q2'' that make M_x = M_y = 0 about the foot origin (the moment is affine in them)."""
        a = ddq_old.copy()
        a[0:2] = 0.0
        n0 = self.moment(q_old, dq_old, a)[1][:2]
        B = np.empty((2, 2))
        for i in range(2):
            e = a.copy()
            e[i] = 1.0
            B[:, i] = self.moment(q_old, dq_old, e)[1][:2] - n0
        return np.linalg.solve(B, -n0)

    def synthesise(self, T: float = HALF_STEP, *, samples: int = 201):
        """Integrate the two ZMP ODEs for q1, q2; return times, q, dq, ddq (18 each)."""
        def full(t, y):
            q, dq, ddq = key_joints(t, T)
            q = np.where(np.isin(np.arange(18), list(KEY)), q, CONSTANT_POSTURE)
            q[0:2], dq[0:2] = y[0:2], y[2:4]
            return q, dq, ddq

        def rhs(t, y):
            q, dq, ddq = full(t, y)
            return np.concatenate([y[2:4], self.waist_accelerations(q, dq, ddq)])

        def static(x):  # initial waist angles: the ZMP at the origin at rest
            q, dq, ddq = full(0.0, np.array([x[0], x[1], 0.0, 0.0]))
            return self.zmp(q, dq, ddq)

        q12 = fsolve(static, np.zeros(2), xtol=1e-12)
        sol = solve_ivp(rhs, (0.0, T), np.array([q12[0], q12[1], 0.0, 0.0]), method="DOP853", rtol=1e-12,
                        atol=1e-13, dense_output=True)
        times = np.linspace(0.0, T, samples)
        Q, DQ, DDQ = [], [], []
        for t in times:
            y = sol.sol(t)
            q, dq, ddq = full(t, y)
            ddq[0:2] = self.waist_accelerations(q, dq, ddq)
            Q.append(q), DQ.append(dq), DDQ.append(ddq)
        return times, np.array(Q), np.array(DQ), np.array(DDQ), sol


def contact_inverse_dynamics(model: FlierModel, data: pin.Data, q, v, a_joints, contacts, obj_kin,
                             *, omega: float = 20.0, zeta: float = 1.0):
    """The general model with the joint accelerations imposed and one sole in FULL contact:
    the basic body's acceleration from the constraint (17) (6 rows for 6 unknowns), then the
    reactions F from the basic body's rows of (18) and the joint torques from the others.
    Returns (a (nv), tau (n), rows, F)."""
    H, h = mass_matrix_and_bias(model, data, q, v)
    feet = kinematics(model, data, q, v)
    i = next(k for k, c in enumerate(contacts) if c is not None)
    rows = constraint_rows(feet[i], contacts[i], obj_kin, v)
    Jb, Jq = rows.J[:, :6], rows.J[:, 6:]
    rhs = -rows.A - 2 * zeta * omega * rows.s_dot - omega ** 2 * rows.s - Jq @ a_joints
    a = np.concatenate([np.linalg.solve(Jb, rhs), a_joints])
    F = np.linalg.solve(Jb.T, H[:6] @ a + h[:6])
    tau = H[6:] @ a + h[6:] - Jq.T @ F
    return a, tau, rows, F, feet[i]


def verify(*, T: float = HALF_STEP, samples: int = 201) -> VerificationResult:
    """Synthesise the half step classically, impose it on the flier in full-sole contact, and
    return both ZMPs in the support foot's frame."""
    classical = SemiInverse()
    times, Q, DQ, DDQ, sol = classical.synthesise(T, samples=samples)

    def joints(t):
        y = sol.sol(t)
        qk, dq, ddq = key_joints(t, T)
        q = np.where(np.isin(np.arange(18), list(KEY)), qk, CONSTANT_POSTURE)
        q[0:2], dq[0:2] = y[0:2], y[2:4]
        ddq[0:2] = classical.waist_accelerations(q, dq, ddq)
        return q, dq, ddq

    model = paper_humanoid()
    ground = ContactObject.ground()
    obj = ground.motion.at(0.0)
    q0, v0 = place_on_object(model, ground, joints=Q[0], height=0.0, level_sole="right_foot")
    data = model.pin_model.createData()
    i = model.sole_index["right_foot"]
    contacts = [None] * len(model.soles)
    contacts[i] = new_contact(kinematics(model, data, q0, v0)[i], frozenset(range(4)), obj)
    origin = obj.to_world(contacts[i].anchor_p)  # the support foot's origin: its sole centre

    def state(y, t):
        qj, dqj, ddqj = joints(t)
        return np.concatenate([y[:3], y[3:7] / np.linalg.norm(y[3:7]), qj]), np.concatenate([y[7:], dqj]), ddqj

    def rhs(t, y):
        q, v, ddqj = state(y, t)
        a = contact_inverse_dynamics(model, data, q, v, ddqj, contacts, obj)[0]
        return np.concatenate([configuration_rate(q, v)[:7], a[:6]])

    # the half step starts at rest (smooth steps), so the basic body starts at rest too
    base = solve_ivp(rhs, (0.0, T), np.concatenate([q0[:7], v0[:6]]), method="DOP853", rtol=1e-11, atol=1e-12,
                     dense_output=True)
    zg, zc, taus = [], [], []
    for t in times:
        q, v, ddqj = state(base.sol(t), t)
        _, tau, rows, F, _ = contact_inverse_dynamics(model, data, q, v, ddqj, contacts, obj)
        force, torque = wrench_from_rows(rows, obj, F, origin)
        zg.append(point_of_zero_tangential_moment(force, torque, obj))  # about the foot origin
        zc.append(classical.zmp(*joints(t)))
        taus.append(tau)
    return VerificationResult(times, Q, np.array(zc), np.array(zg), np.array(taus))
