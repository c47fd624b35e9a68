"""Free-flier dynamics (2), contact dynamics (17)+(18) and plastic impact (19)+(21).

All three are solved through the range-space (Schur complement) form of the saddle-point
system, with a Cholesky factor of H:

    [ H   -J^T ] [ Q_ddot ]   [ T - h            ]
    [ J    0   ] [ F      ] = [ -A - stabilisation ]

The stabilisation term is Baumgarte's 2 zeta omega s_dot + omega^2 s [choice: it keeps the
restricted coordinates at zero over long runs; see `Settings`].
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_factor, cho_solve

from .contact import (
    Character,
    ConstraintRows,
    FootKinematics,
    SoleContact,
    constraint_rows,
    corner_gaps,
    foot_kinematics,
)
from .contact_modes import ContactMode, ForceInputs, rows_in_modes
from .model import FlierModel
from .objects import ObjectKinematics, SupportRegion
from .soft_contact import SoftContact, SoftContactResult
from .spatial import GRAVITY, cross


@dataclass
class SoleReaction:
    """The reaction on one sole in contact (world axes unless named otherwise).

    force: force on the foot (N); torque: torque on the foot about the sole centre (N m);
    normal: force along the object's normal (N); cop: centre of pressure in the sole frame
    (m, FULL contact), or along the edge from its midpoint (m, EDGE); margins: event functions
    that are positive while the CoP is inside the sole (FULL: front, right, rear, left edge) or
    inside the edge (EDGE: towards corner b, towards corner a); all scaled by the normal force so
    they stay continuous through lift-off.
    """

    character: Character
    F: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    normal: float
    cop: np.ndarray
    margins: np.ndarray


@dataclass
class Evaluation:
    """Everything computed at one (t, q, v) for one contact set."""

    t: float
    q: np.ndarray
    v: np.ndarray
    obj: ObjectKinematics
    tau: np.ndarray
    a: np.ndarray
    H: np.ndarray
    feet: list[FootKinematics]
    rows: list[ConstraintRows | None]
    reactions: list[SoleReaction | None]
    gaps: list[np.ndarray] = field(default_factory=list)
    soft: SoftContactResult | None = None  # the soft contact of the other body parts, if modelled
    contacts: list = field(default_factory=list)  # the contact set it was solved for
    compliant: frozenset = frozenset()  # the soles in compliant contact (their corner spheres act)
    source: str = "reference"  # who computed it: "reference" (this module) or "kernel" (flier_model/kernel)


def mass_matrix_and_bias(model: FlierModel, data: pin.Data, q: np.ndarray, v: np.ndarray):
    """H(Q) (symmetric, nv x nv) and h(Q, Q_dot) (Coriolis, centrifugal and gravity terms)."""
    H, h_velocity = mass_matrix_and_velocity_bias(model, data, q, v)
    return H, h_velocity - H @ gravity_acceleration(q, model.nv)


def mass_matrix_and_velocity_bias(model: FlierModel, data: pin.Data, q: np.ndarray, v: np.ndarray):
    """H(Q) and the velocity-product part of h (no gravity)."""
    pm = model.pin_model_no_gravity
    H = pin.crba(pm, data, q)
    H = np.triu(H) + np.triu(H, 1).T  # Pinocchio fills the upper triangle only
    return H, pin.nle(pm, data, q, v).copy()


def gravity_acceleration(q: np.ndarray, nv: int) -> np.ndarray:
    """The generalised acceleration that moves every point of the flier by g: the basic body's
    linear acceleration R^T g (body axes), nothing else. Uniform gravity enters the dynamics
    exactly as H times it, so adding it after the solve instead of putting it in h keeps free
    fall free of round-off in the joints (they stay at rest to the last bit)."""
    x, y, z, w = q[3:7]
    R = pin.Quaternion(w, x, y, z).toRotationMatrix()
    e = np.zeros(nv)
    e[:3] = R.T @ np.array([0.0, 0.0, -GRAVITY])
    return e


def kinematics(model: FlierModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> list[FootKinematics]:
    pm = model.pin_model
    pin.forwardKinematics(pm, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(pm, data, q)
    pin.updateFramePlacements(pm, data)
    return [foot_kinematics(model, data, i) for i in range(len(model.soles))]


def evaluate(model: FlierModel, data: pin.Data, t: float, q: np.ndarray, v: np.ndarray,
             obj: ObjectKinematics, tau: np.ndarray, contacts, *, omega: float, zeta: float,
             soft: SoftContact | None = None, modes: Sequence[ContactMode] = (),
             compliant_soles=frozenset(), walls=(), support: SupportRegion = SupportRegion.plane()) -> Evaluation:
    """Solve the dynamics at one instant: free flier when no contact, else (17)+(18).

    Args:
        tau: joint torques (n), N m.
        contacts: per sole, a SoleContact or None.
        omega, zeta: Baumgarte stabilisation frequency (rad/s) and damping ratio.
        soft: the soft contact of the other body parts (its forces are applied forces, known
            before the solve, like the joint torques).
        modes: the contact modes beyond the paper's no-slip contact (contact_modes.py), e.g.
            Coulomb friction (friction.StickSlip: a contact whose `slip` is set takes its slip
            rows): their rows and applied forces.
        compliant_soles: indices of the soles in compliant contact (their corner spheres act).
        walls, support: the object's walls (objects.Wall) and support region, for the soft contact.
    """
    H, h_velocity = mass_matrix_and_velocity_bias(model, data, q, v)
    feet = kinematics(model, data, q, v)
    T = np.concatenate([np.zeros(6), tau])
    inputs = ForceInputs(data, obj, v, contacts, feet, compliant_soles, walls, support)
    soft_result = soft.result(inputs) if soft is not None else None
    if soft_result is not None:
        T = T + soft_result.generalized_force
    for mode in modes:
        force = mode.applied_force(inputs)
        if force is not None:
            T = T + force
    rows = [rows_in_modes(modes, c, constraint_rows(fk, c, obj, v), i) if c is not None else None
            for i, (fk, c) in enumerate(zip(feet, contacts))]
    active = [r for r in rows if r is not None]
    chol = cho_factor(H)
    a0 = gravity_acceleration(q, model.nv) + cho_solve(chol, T - h_velocity)
    reactions: list[SoleReaction | None] = [None] * len(rows)
    if active:
        J = np.vstack([r.J for r in active])
        G = np.vstack([r.G for r in active])  # = J unless a contact slips (friction.py)
        rhs = -np.concatenate([r.A + 2 * zeta * omega * r.s_dot + omega ** 2 * r.s for r in active])
        MinvGT = cho_solve(chol, G.T)
        F_all = solve_reactions(J @ MinvGT, rhs - J @ a0)
        a = a0 + MinvGT @ F_all
        k = 0
        for i, r in enumerate(rows):
            if r is None:
                continue
            m = len(r.A)
            reactions[i] = sole_reaction(model, i, feet[i], contacts[i], r.all_rows, obj,
                                         r.full_reaction(F_all[k:k + m]))
            k += m
    else:
        a = a0
    gaps = [corner_gaps(fk, obj) for fk in feet]
    return Evaluation(t, q, v, obj, tau, a, H, feet, rows, reactions, gaps, soft_result, list(contacts),
                      frozenset(compliant_soles))


def wrench_from_rows(rows: ConstraintRows, obj: ObjectKinematics, F: np.ndarray, p_ref: np.ndarray):
    """World force and torque about p_ref of the reaction F of one contact's rows."""
    force = obj.R @ F[:3]
    torque = rows.rot_axes.T @ F[3:] + cross(rows.p_point - p_ref, force)
    return force, torque


def sole_reaction(model: FlierModel, i: int, fk: FootKinematics, contact: SoleContact,
                  rows: ConstraintRows, obj: ObjectKinematics, F: np.ndarray) -> SoleReaction:
    force, torque = wrench_from_rows(rows, obj, F, fk.p_center)
    normal = float(F[2])
    sole = model.soles[i]
    ch = contact.character
    if ch == Character.FULL:
        xS, yS, zS = fk.R_S.T
        fn = zS @ force
        tx, ty = xS @ torque, yS @ torque
        half_l, half_w = sole.length / 2, sole.width / 2
        # CoP in the sole frame: x = -ty/fn, y = tx/fn; margins = fn * (distance to each edge)
        margins = np.array([half_l * fn + ty, half_w * fn + tx, half_l * fn - ty, half_w * fn - tx])
        cop = np.array([-ty / fn, tx / fn]) if fn != 0 else np.full(2, np.nan)
    elif ch == Character.EDGE:
        a_idx, b_idx = contact.edge_corners()
        e = fk.p_corners[b_idx] - fk.p_corners[a_idx]
        half = np.linalg.norm(e) / 2
        e /= 2 * half
        n = obj.R[:, 2]
        torque_mid = torque + cross(fk.p_center - rows.p_point, force)
        lever = torque_mid @ cross(n, e)  # = -c * f_n, c the CoP along e from the midpoint
        margins = np.array([half * normal + lever, half * normal - lever])
        cop = np.array([-lever / normal if normal != 0 else np.nan])
    else:
        margins = np.zeros(0)
        cop = np.zeros(0)
    return SoleReaction(ch, F, force, torque, normal, cop, margins)


def solve_impact(H: np.ndarray, J: np.ndarray, target_jump: np.ndarray, G: np.ndarray | None = None):
    """Plastic impact: H dQ = G^T P (19) and J dQ = target_jump (21, = -s_dot^c(t0-)); G = J
    unless a contact slides through the impact (its friction impulse folded in, friction.py).

    Returns:
        (dQ, P): velocity jump (nv) and impulse (m), in the rows' axes.
    """
    chol = cho_factor(H)
    MinvGT = cho_solve(chol, (J if G is None else G).T)
    P = minimum_norm_solve(J @ MinvGT, target_jump)
    return MinvGT @ P, P


# [choice] The reaction system's rank, relative to its largest singular value: a direction whose
# singular value is below RANK_CUT of the largest carries no reaction, one above RANK_KEEP carries
# all of it, and between the two its share rises smoothly (in log of the ratio), so that the
# reaction stays continuous when a singular value drifts through the band. A full-rank system
# (every ratio above RANK_KEEP) is solved exactly as without the rule. docs/friction-solve.md.
RANK_CUT, RANK_KEEP = 1e-10, 1e-8


def rank_weight(ratio: np.ndarray) -> np.ndarray:
    """The share of a direction in the reaction, by its singular value over the largest: 0 at or
    below RANK_CUT, 1 at or above RANK_KEEP, a smoothstep in log10 between (kernel.cpp: rank_weight)."""
    lo, hi = np.log10(RANK_CUT), np.log10(RANK_KEEP)
    with np.errstate(divide="ignore"):
        x = np.clip((np.log10(ratio) - lo) / (hi - lo), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def minimum_norm_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The solution of A x = b (A = J H^-1 G^T, the contact rows' Schur complement), rank-robust:
    the least squares when every singular value is above RANK_KEEP of the largest, else the
    minimum-norm solution with each singular direction weighted by rank_weight. Two soles can
    restrict the same freedom (the Bioloid's legs have no hip yaw, so in double support on flat
    soles both soles' yaw rows fix the torso's yaw): A is then singular, its smallest singular
    value round-off that drifts."""
    x, _, _, s = np.linalg.lstsq(A, b, rcond=1e-12)
    if s[-1] >= RANK_KEEP * s[0]:
        return x  # full rank: the solution
    U, s, Vt = np.linalg.svd(A)
    w = rank_weight(s / s[0])
    return Vt.T @ np.divide(w * (U.T @ b), s, out=np.zeros_like(s), where=w > 0)


def solve_reactions(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The multipliers of A F = b, A = J H^-1 G^T: one sole's rows (6 or fewer) by LU, more by
    minimum_norm_solve (kernel.cpp does the same)."""
    if len(b) <= 6:
        return np.linalg.solve(A, b)
    return minimum_norm_solve(A, b)


def pd_torque(model: FlierModel, q: np.ndarray, v: np.ndarray, q_ref, dq_ref, tau_ff,
              k: np.ndarray | None = None, b: np.ndarray | None = None) -> np.ndarray:
    """Local PD control (22): tau = -k (q - q*) - b (q_dot - q_dot*) + tau_ff (N m)."""
    k = model.k if k is None else k
    b = model.b if b is None else b
    return -k * (q[7:] - q_ref) - b * (v[6:] - dq_ref) + tau_ff
