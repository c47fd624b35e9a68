"""The contact automaton's solves at one instant: consistent corner sets, the projection onto the
contact constraints, and the plastic impact (19)+(21) re-solved until its contact set is
consistent. Functions of explicit arguments; the automaton (simulator.py) applies their results.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .contact import (
    Character,
    SoleContact,
    character_of,
    constraint_rows,
    corner_normal_accelerations,
    corner_normal_velocities,
    new_contact,
)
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


PUSHED_IN = -1e-6  # m/s^2: a released corner accelerating into the surface faster than this is pushed in
#                   (at a switch to EDGE/CORNER its acceleration is zero up to round-off)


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


def project(model, data, modes, q: np.ndarray, v: np.ndarray, contacts, obj, *, compiled=None):
    """(q, v) projected onto the contacts: Newton on s^c = 0, the H metric on s_dot^c = 0.

    `compiled(q, v)`, if given, is the evaluation of these contacts at this instant by the
    compiled kernel (its rows in each contact's mode and H, the reference's to round-off), or
    None where the kernel does not apply: one native call per iteration instead of the
    kinematics here, which are the fallback."""
    if all(c is None for c in contacts):
        return q, v

    def rows_and_inertia(q, need_inertia: bool):
        ev = compiled(q, v) if compiled is not None else None
        if ev is not None:
            return [r for r in ev.rows if r is not None], ev.H
        H = mass_matrix_and_bias(model, data, q, v)[0] if need_inertia else None
        feet = kinematics(model, data, q, v)
        return [r for r in mode_rows(model, modes, feet, contacts, obj, v) if r is not None], H

    pm = model.pin_model
    for _ in range(6):
        rows, _ = rows_and_inertia(q, False)
        err = np.concatenate([r.s for r in rows])
        if np.max(np.abs(err)) < 1e-14:
            break
        J = np.vstack([r.J for r in rows])
        q = pin.integrate(pm, q, -np.linalg.lstsq(J, err, rcond=None)[0])
    rows, H = rows_and_inertia(q, True)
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
        slow = approach < s.settle_speed  # [choice] a slow slap ends rocking: keep the full set, no re-solve
        changed = False
        k = 0
        for i in order:
            m = len(rows[i].A)
            Pi = rows[i].full_reaction(P[k:k + m])
            k += m
            if slow:  # its friction still holds: a sticking impulse outside the cone slides
                changed |= _slides_through(modes, proposed, i, rows[i].all_rows, Pi, tol)
                continue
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
            changed |= _slides_through(modes, proposed, i, rows[i].all_rows, Pi, tol)
        if not changed:
            break
    else:
        raise RuntimeError(f"impact at t = {ev.t} s: no consistent contact set after 12 re-solves")
    v_after = ev.v + dv
    impulses, k = {}, 0
    for i in order:
        m = len(rows[i].A)
        impulses[i] = (rows[i].all_rows, rows[i].full_reaction(P[k:k + m]))  # a sliding contact's friction included
        k += m
    if approach >= s.settle_speed:
        approaching = corners_approaching(s, support, ev, proposed, compliant, v_after)
        if approaching:
            solved = consistent_impact(model, s, modes, ev, contacts, compliant, support, impacting, e, tol)
            note = ", ".join(f"{model.soles[i].name} corner {c} at {-vn:.3g} m/s" for i, (c, vn) in approaching.items())
            if solved is None:
                warnings.append(f"the re-solved contact set leaves {note} approaching the surface, and no contact "
                                "set with its friction modes is consistent; kept")
            else:
                proposed, v_after, impulses = solved
                warnings.append(f"the re-solved contact set left {note} approaching the surface: the contact set "
                                "and its friction modes solved together instead")
    return _outcome(model, ev, proposed, v_after, impulses, impacting, e, before, warnings)


def _slides_through(modes, proposed, i: int, rows_full, P_i, tol: float) -> bool:
    """[choice] A sticking impulse outside the cone: a sliding impact (the modes' impact_mode).
    Returns whether sole i's contact changed."""
    for mode in modes:
        sliding = mode.impact_mode(proposed[i], i, rows_full, P_i, tol)
        if sliding is not None:
            proposed[i] = sliding
            return True
    return False


def _outcome(model, ev: Evaluation, contacts, v_after, impulses: dict, impacting, e, before, warnings) -> ImpactOutcome:
    """The ImpactOutcome of a solved impact (impulses: sole -> (its sticking rows, impulse on them))."""
    obj = ev.obj
    dv = v_after - ev.v
    energy_lost = 0.5 * ev.v @ ev.H @ ev.v - 0.5 * v_after @ ev.H @ v_after
    impulse_world = np.zeros(3)
    sole_impulses = {}
    for i in sorted(impulses):
        rows, Pi = impulses[i]
        f, tq = wrench_from_rows(rows, obj, Pi, ev.feet[i].p_center)
        impulse_world += f
        sole_impulses[model.soles[i].name] = (obj.R.T @ f, obj.R.T @ tq)
    P = np.concatenate([impulses[i][1] for i in sorted(impulses)]) if impulses else np.zeros(0)
    record = ImpactRecord(ev.t, dv, impulse_world, sole_impulses, P, energy_lost, ev.v, v_after)
    return ImpactOutcome(contacts, v_after, impacting, e, before, record, list(warnings))


APPROACH_TOLERANCE = 1e-9  # m/s: a corner an impact releases that still approaches faster than this re-touches at once


def corners_approaching(settings, support, ev: Evaluation, contacts, compliant, v_after) -> dict:
    """Sole -> (corner, its normal velocity) of the fastest-approaching corner at the surface that
    the contact set releases, after an impact that leaves the velocity v_after; soles without one
    left out."""
    out = {}
    for i, fk in enumerate(ev.feet):
        if i in compliant:
            continue
        held = contacts[i].corners if contacts[i] is not None else frozenset()
        free = sorted(corners_at_surface(settings, support, ev, i) - held)
        if not free:
            continue
        vn = corner_normal_velocities(fk, ev.obj, v_after)
        k = min(free, key=lambda c: vn[c])
        if vn[k] < -APPROACH_TOLERANCE:
            out[i] = (k, float(vn[k]))
    return out


def corner_set_options(pool: frozenset[int]) -> list[frozenset[int]]:
    """The contact sets a sole whose corners `pool` are at the surface may have: the whole sole
    (three or four corners), each edge, each corner, none."""
    options = [pool] if len(pool) >= 3 else []
    options += [frozenset(p) for p in ((0, 1), (1, 2), (2, 3), (3, 0)) if set(p) <= pool]
    options += [frozenset([c]) for c in sorted(pool)]
    return options + [frozenset()]


def consistent_impact(model, settings, modes, ev: Evaluation, contacts, compliant, support, impacting, e: float,
                      tol: float):
    """The contact set and the contact modes of an impact chosen together with its impulse, or None
    if no choice is consistent: every choice of corners at the surface per sole (the whole sole, an
    edge, a corner, none) with the impulse and friction modes the modes solve for it (Moreau's
    law, friction.StickSlip.impact_modes; without friction the sticking impulse) is consistent when
    each contact's normal impulse pushes, its CoP lies on it and no corner it releases approaches
    the surface after the impact: the complementarity of the corners' normal impulses and
    velocities. Of the consistent choices the one restricting the most rows is kept (then the
    fewest slipping contacts). Returns (contacts, velocity after, sole -> (rows, impulse))."""
    obj = ev.obj
    involved = [i for i in range(len(ev.feet)) if i not in compliant and (contacts[i] is not None or i in impacting)]
    pools = {i: corners_at_surface(settings, support, ev, i) | (contacts[i].corners if contacts[i] else frozenset())
             for i in involved}
    choices = sorted(itertools.product(*(corner_set_options(pools[i]) for i in involved)),
                     key=lambda sets: -sum(character_of(c).m for c in sets))
    best, best_sliding, best_restricted = None, 0, 0
    for sets in choices:
        trial = list(contacts)
        for i, corners in zip(involved, sets):
            old = contacts[i]
            keep = old is not None and old.slip is None and old.corners == corners
            trial[i] = old if keep else (new_contact(ev.feet[i], corners, obj) if corners else None)
        present = {i: trial[i] for i in involved if trial[i] is not None}
        if not present:
            continue
        restricted = sum(trial[i].character.m for i in present)
        if best is not None and restricted < best_restricted:
            break  # the choices are sorted: fewer rows than the best one found from here on
        rows = {i: constraint_rows(ev.feet[i], present[i], obj, ev.v) for i in present}
        order = sorted(present)
        target = np.concatenate([-(1.0 + (e if i in impacting else 0.0)) * rows[i].s_dot for i in order])
        solved = None
        for mode in modes:
            solved = mode.impact_modes(present, rows, ev.H, target, tol)
            if solved is not None:
                break
        J = np.vstack([rows[i].J for i in order])
        if solved is None:
            dv, P = solve_impact(ev.H, J, target)
            after, ok = dict(present), True
        else:
            P, after, ok = solved
            dv = np.linalg.solve(ev.H, J.T @ P)
        if not ok or (solved is None and np.max(np.abs(J @ dv - target)) > 1e-9 * max(1.0, np.max(np.abs(target)))):
            continue  # the modes inconsistent, or (without friction) the rows' jump not reached
        impulses, k = {}, 0
        for i in order:
            m = len(rows[i].A)
            impulses[i] = (rows[i], P[k:k + m])
            k += m
            margins = sole_reaction(model, i, ev.feet[i], present[i], rows[i], obj, impulses[i][1]).margins
            if impulses[i][1][2] < -tol or np.min(margins, initial=0.0) < -tol:
                ok = False
        result = [after.get(i, trial[i]) if i in involved else trial[i] for i in range(len(trial))]
        if not ok or corners_approaching(settings, support, ev, result, compliant, ev.v + dv):
            continue
        sliding = sum(c.slip is not None for c in after.values())
        if best is None or sliding < best_sliding:
            best, best_sliding, best_restricted = (result, ev.v + dv, impulses), sliding, restricted
    return best


def consistent_contact_set(settings, modes, evaluate, ev: Evaluation, contacts, compliant, support, tol: float):
    """The contact set and contact modes of every sole chosen together at force level, or None
    if no choice is consistent: the force-level counterpart of consistent_impact. Every choice
    of resting corners per sole (the whole sole, an edge, a corner, none), each contact first
    sticking and then in the modes the modes solve with the dynamics (a contact that cannot
    stick slips), is consistent when each normal force pushes, each CoP lies on its contact, no
    corner it releases is pushed into the surface and no mode finds a paradox: the
    complementarity of the corners' normal forces and accelerations. `evaluate(contacts)` is the
    dynamics at this instant with those contacts. Of the consistent choices the one restricting
    the most rows is kept, then the fewest slipping contacts. Returns (the contacts or None, the
    number of choices tried)."""
    involved = [i for i in range(len(ev.feet)) if i not in compliant]
    pools = {i: corners_resting(settings, support, ev, i) | (contacts[i].corners if contacts[i] else frozenset())
             for i in involved}
    choices = sorted(itertools.product(*(corner_set_options(pools[i]) for i in involved)),
                     key=lambda sets: -sum(character_of(c).m for c in sets))
    best, best_sliding, best_restricted, tried = None, 0, 0, 0
    for sets in choices:
        restricted = sum(character_of(c).m for c in sets)
        if best is not None and restricted < best_restricted:
            break  # sorted: fewer rows than the best one from here on
        tried += 1
        trial = list(contacts)
        for i, corners in zip(involved, sets):
            old = contacts[i]
            keep = old is not None and old.slip is None and old.corners == corners
            trial[i] = old if keep else (new_contact(ev.feet[i], corners, ev.obj) if corners else None)
        trial_ev = _in_consistent_modes(modes, evaluate, trial, involved, tol)
        if trial_ev is None or not _forces_consistent(trial_ev, trial, involved, pools, tol):
            continue
        sliding = sum(trial[i] is not None and trial[i].slip is not None for i in involved)
        if best is None or sliding < best_sliding:
            best, best_sliding, best_restricted = trial, sliding, restricted
    return best, tried


def _in_consistent_modes(modes, evaluate, trial, involved, tol: float):
    """The evaluation of `trial` (changed in place) once every contact is in the mode the modes
    find consistent with the dynamics, or None at a paradox or if the modes do not settle."""
    for _ in range(4):
        ev = evaluate(trial)
        changed = False
        for i in involved:
            for mode in modes:
                if trial[i] is None:
                    break
                if mode.paradox(trial[i], i, ev) is not None:
                    return None
                proposal = mode.consistent(trial[i], i, ev, tol)
                if proposal is not None:
                    trial[i], changed = proposal[0], True
        if not changed:
            return ev
    return None


def _forces_consistent(ev: Evaluation, trial, involved, pools, tol: float) -> bool:
    """Each contact of `trial` pushes with its CoP on it, and no resting corner it leaves out is
    pushed into the surface."""
    for i in involved:
        c = trial[i]
        if c is not None and (ev.reactions[i].normal < -tol or np.min(ev.reactions[i].margins, initial=0.0) < -tol):
            return False
        released = pools[i] - (c.corners if c is not None else frozenset())
        if released:
            acc = corner_normal_accelerations(ev.feet[i], ev.obj, ev.v, ev.a)
            if min(acc[k] for k in released) < PUSHED_IN:
                return False
    return True
