"""The contact automaton's solves at one instant: consistent corner sets, the projection onto the
contact constraints, and the plastic impact (19)+(21) re-solved until its contact set is
consistent. Functions of explicit arguments; the automaton (simulator.py) applies their results.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .contact import Character, SoleContact, constraint_rows, corner_normal_velocities, new_contact
from .contact_modes import rows_in_modes
from .dynamics import Evaluation, kinematics, mass_matrix_and_bias, sole_reaction, solve_impact, wrench_from_rows


@dataclass
class ImpactRecord:
    """Velocity jump and impulses of one impact (the paper's Table 1)."""

    t: float
    dv: np.ndarray                 # velocity jump, Pinocchio v coordinates
    impulse: np.ndarray            # total impulse on the flier, world axes (N s)
    sole_impulses: dict            # sole name -> (force impulse, torque impulse about the sole
    #                                centre), object axes (N s, N m s)
    raw: np.ndarray                # P of (19)+(21), in the rows' axes
    energy_lost: float             # J
    v_before: np.ndarray
    v_after: np.ndarray


def consistent_corners(contact: SoleContact, normal: float, margins: np.ndarray, tol: float) -> frozenset[int]:
    """The corner set a contact should have given its normal force (or impulse) and CoP margins.

    A pulling normal reaction releases the sole; a CoP beyond edges keeps only the corners of
    those edges (beyond one edge: that edge; beyond two: their common corner).
    """
    if normal < -tol:
        return frozenset()
    ch = contact.character
    if ch == Character.FULL:
        beyond = [k for k in range(4) if margins[k] < -tol]
        if not beyond:
            return contact.corners
        corners = set(range(4))
        for k in beyond:
            corners &= {k, (k + 1) % 4}
        return frozenset(corners & set(contact.corners)) or contact.corners
    if ch == Character.EDGE:
        a, b = contact.edge_corners()
        if margins[0] < -tol:
            return frozenset([b])
        if margins[1] < -tol:
            return frozenset([a])
    return contact.corners


def corners_at_surface(settings, support, ev: Evaluation, i: int) -> frozenset[int]:
    """Sole i's corners at the support surface (within touch_tolerance) and inside its region."""
    tol = settings.touch_tolerance + settings.gap_hysteresis
    return frozenset(k for k in range(4) if ev.gaps[i][k] <= tol
                     and support.contains(ev.obj.to_object(ev.feet[i].p_corners[k])))


def corners_resting(settings, support, ev: Evaluation, i: int) -> frozenset[int]:
    """Corners at the surface that are not moving away from it."""
    at = corners_at_surface(settings, support, ev, i)
    if not at:
        return at
    vn = corner_normal_velocities(ev.feet[i], ev.obj, ev.v)
    return frozenset(k for k in at if vn[k] < 1e-9)


def mode_rows(model, modes, feet, contacts, obj, v) -> list:
    """Each contact's rows in its mode (the slip rows of a slipping contact), None if free."""
    return [rows_in_modes(modes, c, constraint_rows(fk, c, obj, v), i) if c is not None else None
            for i, (fk, c) in enumerate(zip(feet, contacts))]


def project(model, data, modes, q: np.ndarray, v: np.ndarray, contacts, obj):
    """(q, v) projected onto the contacts: Newton on s^c = 0, the H metric on s_dot^c = 0."""
    if all(c is None for c in contacts):
        return q, v
    pm = model.pin_model
    for _ in range(6):
        feet = kinematics(model, data, q, v)
        rows = [r for r in mode_rows(model, modes, feet, contacts, obj, v) if r is not None]
        err = np.concatenate([r.s for r in rows])
        if np.max(np.abs(err)) < 1e-14:
            break
        J = np.vstack([r.J for r in rows])
        q = pin.integrate(pm, q, -np.linalg.lstsq(J, err, rcond=None)[0])
    H, _ = mass_matrix_and_bias(model, data, q, v)
    feet = kinematics(model, data, q, v)
    rows = [r for r in mode_rows(model, modes, feet, contacts, obj, v) if r is not None]
    J = np.vstack([r.J for r in rows])
    sdot = np.concatenate([r.s_dot for r in rows])
    dv, _ = solve_impact(H, J, -sdot)
    return q, v + dv


@dataclass
class ImpactOutcome:
    """A solved impact: the contacts and velocity after it, which soles impacted (they rebound
    when e > 0), their characters before, its record and the warnings for the event log."""

    contacts: list
    v: np.ndarray
    impacting: list
    restitution: float
    before: list
    record: ImpactRecord
    warnings: list


def plastic_impact(model, settings, modes, ev: Evaluation, contacts, compliant, support,
                   force_tolerance: float) -> ImpactOutcome | None:
    """Plastic impact (19)+(21) with every sole that touches at `ev` (the reference's
    evaluation), re-solved until consistent; None if no corner touches (a side entry)."""
    s = settings
    obj = ev.obj
    before = [c.character if c is not None else Character.NONE for c in contacts]
    proposed = list(contacts)
    impacting = []
    approach = 0.0
    for i, fk in enumerate(ev.feet):
        touching = contacts[i].corners if contacts[i] is not None else frozenset()
        if i in compliant:  # its spheres carry it: no rigid touch (it would be re-attached at once)
            continue
        new = corners_at_surface(s, support, ev, i) - touching
        if new:
            impacting.append(i)
            proposed[i] = new_contact(fk, touching | new, obj)
            approach = max(approach, -corner_normal_velocities(fk, obj, ev.v)[list(new)].min())
    if not impacting:
        return None
    # [choice] Poisson's restitution on the whole impulse of the impacting soles: their
    # restricted velocities all rebound by e (P = (1 + e) P_plastic), which can only lose
    # energy (KE loss = (1 - e^2) times the plastic loss); below settle_speed the impact is
    # plastic, so bounces end instead of going on for ever (Zeno).
    e = s.restitution if approach >= s.settle_speed else 0.0
    tol = force_tolerance * 1e-3
    warnings: list[str] = []
    for _ in range(12):
        warnings.clear()
        rows = {i: r for i, r in enumerate(mode_rows(model, modes, ev.feet, proposed, obj, ev.v)) if r is not None}
        order = sorted(rows)
        J = np.vstack([rows[i].J for i in order])
        G = np.vstack([rows[i].G for i in order])
        target = []
        for i in order:
            t_i = -rows[i].s_dot.copy()
            if i in impacting:
                t_i *= 1.0 + e
            target.append(t_i)
        dv, P = solve_impact(ev.H, J, np.concatenate(target), G)
        if approach < s.settle_speed:
            break  # [choice] a slow slap ends rocking: keep the full set, no re-solve
        changed = False
        k = 0
        for i in order:
            m = len(rows[i].A)
            Pi = rows[i].full_reaction(P[k:k + m])
            k += m
            margins = sole_reaction(model, i, ev.feet[i], proposed[i], rows[i].all_rows, obj, Pi).margins
            corners = consistent_corners(proposed[i], Pi[2], margins, tol)
            if not corners and i in impacting:
                # [choice] A sticking impact whose normal impulse pulls would need sliding,
                # which is not modelled: keep the contact and say so in the event log.
                warnings.append(f"{model.soles[i].name}: normal impulse {Pi[2]:.4g} N s pulls "
                                "(the impact would need sliding, not modelled); contact kept")
                continue
            if corners != proposed[i].corners:
                proposed[i] = new_contact(ev.feet[i], corners, obj) if corners else None
                changed = True
                continue
            for mode in modes:  # [choice] a sticking impulse outside the cone: a sliding impact
                sliding = mode.impact_mode(proposed[i], i, rows[i].all_rows, Pi, tol)
                if sliding is not None:
                    proposed[i] = sliding
                    changed = True
        if not changed:
            break
    else:
        raise RuntimeError(f"impact at t = {ev.t} s: no consistent contact set after 12 re-solves")
    v_after = ev.v + dv
    energy_lost = 0.5 * ev.v @ ev.H @ ev.v - 0.5 * v_after @ ev.H @ v_after
    impulse_world = np.zeros(3)
    sole_impulses = {}
    k = 0
    full = []
    for i in order:
        m = len(rows[i].A)
        full.append(rows[i].full_reaction(P[k:k + m]))
        f, tq = wrench_from_rows(rows[i].all_rows, obj, full[-1], ev.feet[i].p_center)
        k += m
        impulse_world += f
        sole_impulses[model.soles[i].name] = (obj.R.T @ f, obj.R.T @ tq)
    P = np.concatenate(full)  # on every row of the sticking rows (a sliding contact's friction included)
    record = ImpactRecord(ev.t, dv, impulse_world, sole_impulses, P, energy_lost, ev.v, v_after)
    return ImpactOutcome(proposed, v_after, impacting, e, before, record, list(warnings))
