"""Coulomb friction at the rigid sole contacts: the stick and slip modes (docs/method.md §9).

A rigid contact's tangential motion is a discrete mode, as Simbody's stick/slip contact
(its `SoleContact.slip`):

- *stick* (slip is None): the rows of contact.py as they are: the tangential translations of
  the constraint point (rows x, y, object axes) and, for a FULL or EDGE contact, the rotation
  about the sole's normal (its last row) are restricted. Valid while the tangential reaction
  lies inside the friction cone, `stick_margin` >= 0.
- *slip* (slip = a unit direction): those rows are freed and replaced by the kinetic friction
  force, mu_k F_n against the slip, coupled to the normal force F_n in the same solve.

The tangential quantities are written as one generalised vector per contact, in object axes:

    slip velocity  w = (u_x, u_y, rho omega_n)       friction  f = (F_x, F_y, M_n / rho)

with u the constraint point's velocity relative to the object, omega_n the sole's rotation
rate about its normal relative to the object, M_n the reaction torque about it, and rho the
contact's torsional radius: the mean distance of a uniformly pressed sole from its centre
(FULL), a quarter of the edge's length (EDGE), 0 for a corner (no torsion row). Stick holds
while |f| <= mu_s F_n; in slip f = -mu_k F_n w / |w|. [choice: an ellipsoidal limit surface
(Howe and Cutkosky), exact for a point, the usual approximation for a pressed patch.]

In slip the multiplier of the normal row carries the friction with it: the reaction is
F_full = E F_red, with E the selection of the kept rows plus the friction column
-mu_k (w_x, w_y, rho w_n) on the normal's column, so the generalised force is
J_full^T E F_red and the solve uses the force rows G = E^T J_full beside the constraint rows
J_red (contact.py keeps the rows; this module only transforms them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import friction_solve
from .contact import Character, ConstraintRows, SoleContact, free_axis_of_edge, new_contact
from .contact_modes import ContactMode, ModeEvent
from .model import Sole
from .spatial import GRAVITY

NORMAL_ROW = 2


@dataclass(frozen=True)
class Friction:
    """Static and kinetic Coulomb coefficients of the sole-object pair [choice].

    Defaults for a rubber shoe sole on a dry steel deck: static 0.6, kinetic 0.5 (dry rubber
    on steel is commonly given as 0.6-0.8 static in engineering friction tables; walkway
    safety practice takes 0.5 as the threshold of a safe floor), so a deck becomes slippery
    near tan(theta) = 0.6, about 31 degrees of heel, or at 0.6 g of lateral acceleration.
    """

    static: float = 0.6
    kinetic: float = 0.5

    def __post_init__(self):
        if not (math.isfinite(self.static) and math.isfinite(self.kinetic)) or self.static < 0 or self.kinetic < 0:
            raise ValueError(f"friction coefficients must be finite and >= 0, got static {self.static}, "
                             f"kinetic {self.kinetic}")
        if self.kinetic > self.static:
            raise ValueError(f"the kinetic friction coefficient ({self.kinetic}) must not exceed the static "
                             f"one ({self.static})")


def normal_row(rows: ConstraintRows) -> int:
    """Index of the normal row among a contact's rows in its mode."""
    return NORMAL_ROW if rows.expand is None else int(np.nonzero(rows.expand[NORMAL_ROW])[0][0])


def torsional_radius(character: Character, length: float, width: float) -> float:
    """rho of a contact (m): mean distance from the centre of a uniformly pressed rectangle
    length x width (FULL), a quarter of the edge (EDGE, the edge's length given as `length`),
    0 for a corner."""
    if character == Character.FULL:
        return mean_distance_in_rectangle(length, width)
    if character == Character.EDGE:
        return length / 4
    return 0.0


def mean_distance_in_rectangle(length: float, width: float) -> float:
    """Mean of sqrt(x^2 + y^2) over the rectangle [-a, a] x [-b, b], a = length/2, b = width/2:
    the integral over one quadrant, (2abd + a^3 ln((b + d)/a) + b^3 ln((a + d)/b)) / 6 with
    d = sqrt(a^2 + b^2), divided by its area ab."""
    a, b = length / 2, width / 2
    d = math.hypot(a, b)
    integral = (2 * a * b * d + a ** 3 * math.log((b + d) / a) + b ** 3 * math.log((a + d) / b)) / 6
    return integral / (a * b)


def torsion_row(contact: SoleContact, rows: ConstraintRows) -> int | None:
    """Index of the row that restricts the rotation about the sole's normal (None: a corner)."""
    return _torsion_index(contact, len(rows.A))


def _torsion_index(contact: SoleContact, n_rows: int) -> int | None:
    """The last of a FULL or EDGE contact's n_rows full rows is its rotation about the normal."""
    return n_rows - 1 if contact.character in (Character.FULL, Character.EDGE) else None


def tangential(contact: SoleContact, values: np.ndarray, rho: float) -> np.ndarray:
    """The generalised tangential vector (x, y, rho * normal rotation) of values on the contact's
    full rows (a slip velocity from s_dot) or (x, y, torque / rho) of a reaction on them: pass
    `rho` or 1/rho. The rotation about the normal is the last full row (torsion_row)."""
    k = _torsion_index(contact, len(values))
    if k is None or rho == 0:
        return np.array([values[0], values[1]])
    return np.array([values[0], values[1], rho * values[k]])


def stick_margin(contact: SoleContact, F: np.ndarray, friction: Friction, rho: float) -> float:
    """mu_s F_n - |f| of a sticking contact's reaction F (its full rows): >= 0 inside the cone."""
    f = tangential(contact, F, 1.0 / rho if rho > 0 else 0.0)
    return friction.static * F[NORMAL_ROW] - float(np.linalg.norm(f))


def slip_rows(contact: SoleContact, rows: ConstraintRows, friction: Friction, rho: float,
              direction: np.ndarray) -> ConstraintRows:
    """The rows of a slipping contact: tangential rows freed, the friction folded into the
    normal row's force direction (see the module docstring). `direction` is the unit slip
    direction w / |w| (the stored one while the slip speed is zero)."""
    k = torsion_row(contact, rows)
    freed = {0, 1} | ({k} if k is not None else set())
    kept = [i for i in range(len(rows.A)) if i not in freed]
    E = np.zeros((len(rows.A), len(kept)))
    for col, i in enumerate(kept):
        E[i, col] = 1.0
    col_n = kept.index(NORMAL_ROW)
    E[0, col_n] = -friction.kinetic * direction[0]
    E[1, col_n] = -friction.kinetic * direction[1]
    if k is not None and len(direction) == 3:
        E[k, col_n] = -friction.kinetic * rho * direction[2]
    return replace(rows, J=rows.J[kept], A=rows.A[kept], s=rows.s[kept], s_dot=rows.s_dot[kept],
                   force_rows=E.T @ rows.J, expand=E, full=rows)


IMPACT_SPEED_TOLERANCE = 1e-9  # m/s: a slip velocity after an impact this far against its friction still slides
BLEND_SPEED = 1e-4  # m/s: below about this slip speed the friction's direction leans on the stored one
# Karnopp's stiction band (Karnopp 1985) [choice]: a slip slower than STICTION_SPEED that its own
# deceleration does not stop within STOP_HORIZON (that one is left to its "stick" event, located
# exactly) is at rest in the modes solved with the dynamics, and where static friction holds it
# there it sticks at a settle (StickSlip.stopping). Without it a slip driven at about mu_k F_n creeps at ~BLEND_SPEED,
# where the friction's direction is stiffest (1,000 DOP853 steps per 10 ms window, docs/speed.md).
STICTION_SPEED = 1e-3  # m/s
STOP_HORIZON = 1e-3    # s


def slip_direction(contact: SoleContact, rows_full: ConstraintRows, rho: float):
    """(unit slip direction, slip speed |w|): the direction of w + V exp(-|w| / V) d, V =
    BLEND_SPEED, d the stored direction (the one the slip began with, solved with the dynamics:
    friction_solve.py). [choice] Above 30 V (3 mm/s) that is Coulomb's w / |w| to 1e-13; at the
    onset it is d. With w / |w| alone the friction's direction near w = 0 turns on the scale of
    |w| itself, a stiffness ~ mu F_n / (m |w|) that makes an explicit integrator crawl; since
    |w| + V exp(-|w| / V) >= V the blend bounds it by mu F_n / (m V), and it changes nothing while
    w stays along d."""
    w = tangential(contact, rows_full.s_dot, rho)
    speed = float(np.linalg.norm(w))
    if contact.slip is None:
        return (w / speed if speed > 0 else np.zeros_like(w)), speed
    d = np.asarray(contact.slip, dtype=float)
    blended = w + BLEND_SPEED * math.exp(-speed / BLEND_SPEED) * d
    if blended @ d <= 0:  # reversed past the stop (a stage beyond the "stick" event): keep opposing d
        return d, speed
    return blended / np.linalg.norm(blended), speed


def contact_radius(contact: SoleContact, sole: Sole) -> float:
    """The torsional radius rho (m) of one sole's contact in its current character."""
    ch = contact.character
    if ch == Character.EDGE:  # side edges run along the sole's x axis (its length)
        return torsional_radius(ch, sole.length if free_axis_of_edge(contact) == 0 else sole.width, 0.0)
    return torsional_radius(ch, sole.length, sole.width)


def rows_in_mode(contact: SoleContact, rows: ConstraintRows, sole: Sole, friction: Friction | None) -> ConstraintRows:
    """The rows of a contact in its friction mode: as they are while it sticks (or without
    friction: the paper's no-slip contact), the slip rows while it slips."""
    if contact.slip is None or friction is None:
        return rows
    rho = contact_radius(contact, sole)
    direction, _ = slip_direction(contact, rows, rho)
    return slip_rows(contact, rows, friction, rho, direction)


def _turned(contact: SoleContact, d: np.ndarray) -> SoleContact | None:
    """The slipping contact with slip direction d, or None if it has that direction already."""
    return None if np.allclose(d, contact.slip, atol=1e-9) else replace(contact, slip=tuple(float(x) for x in d))


class StickSlip(ContactMode):
    """The friction automaton of the rigid sole contacts, a contact mode (contact_modes.py): the
    rows of a slipping contact, the events it arms, what they do, and which mode is consistent.

    Events (each a function falling through zero, located like every other):
        "slip"   a sticking contact's tangential reaction reaches the cone: mu_s F_n - |f|;
        "stick"  a slipping contact's slip velocity along its slip direction reaches zero:
                 w . d + STOP_OFFSET (the offset keeps the function positive at the start of a
                 slip from rest and delays the stop by STOP_OFFSET / deceleration, ~1e-12 s).
    """

    kinds = ("slip", "stick")
    STOP_OFFSET = 1e-12      # m/s
    # m/s: at a "stick" event faster than this the slip only turned; slower, its direction is the
    # stored one's more than Coulomb's (BLEND_SPEED), so it stops and its mode is solved with the
    # dynamics at the restart (a slip that turned back and forth at 3e-5 m/s, the ship case at 4.498 s)
    TURN_SPEED = BLEND_SPEED

    def __init__(self, model, friction: Friction):
        self.model = model
        self.friction = friction
        self._radii: dict = {}  # (sole, corners) -> rho: the event functions ask it after every step

    def rows(self, contact: SoleContact, rows: ConstraintRows, i: int) -> ConstraintRows:
        return rows_in_mode(contact, rows, self.model.soles[i], self.friction)

    def creeping(self, contact: SoleContact, i: int, ev) -> bool:
        """A slipping contact in Karnopp's stiction band (STICTION_SPEED, STOP_HORIZON): slower than
        STICTION_SPEED, faster than a slip that has just begun, and not about to stop by itself."""
        if contact.slip is None:
            return False
        w, speed = self.slip_speed(contact, i, ev)
        if not friction_solve.REST_SPEED < speed <= STICTION_SPEED:
            return False
        rows = ev.rows[i].all_rows
        w_dot = tangential(contact, rows.J @ ev.a + rows.A, self.radius(contact, i))
        deceleration = -float(w_dot @ w) / speed
        return not (deceleration > 0 and speed <= deceleration * STOP_HORIZON)

    def stopping(self, contact: SoleContact, i: int, ev):
        """(the contact sticking where it is, log detail) if it creeps (Karnopp's stiction band)
        and sticks in the modes of every contact solved with the dynamics, the creeping ones at
        rest (friction_solve.contact_blocks), else None. The settle then checks the stick again
        on the state projected onto it (`consistent`): where it cannot hold after all, it slips
        again from rest."""
        if not self.creeping(contact, i, ev):
            return None
        j, solution = self.joint_mode(i, ev, self.force_tolerance())
        if solution is None or solution.modes[j] != "stick":
            return None
        return new_contact(ev.feet[i], contact.corners, ev.obj), {
            "reason": "a creeping slip that static friction holds (Karnopp's stiction band)",
            "speed": self.slip_speed(contact, i, ev)[1]}

    def kernel_slip(self, contact: SoleContact, i: int) -> tuple[float, float] | None:
        """The kernel evaluates sticking contacts (the no-slip rows) and slipping ones (rows_in_mode,
        transcribed in kernel.cpp), given a slipping contact's rho and mu_k."""
        return None if contact.slip is None else (self.radius(contact, i), self.friction.kinetic)

    def radius(self, contact: SoleContact, i: int) -> float:
        key = (i, contact.corners)
        rho = self._radii.get(key)
        if rho is None:
            rho = self._radii[key] = contact_radius(contact, self.model.soles[i])
        return rho

    def tangential_reaction(self, contact: SoleContact, i: int, ev) -> np.ndarray:
        rho = self.radius(contact, i)
        return tangential(contact, ev.reactions[i].F, 1.0 / rho if rho > 0 else 0.0)

    def event_tags(self, contacts, ev, arm: float) -> list[ModeEvent]:
        out = []
        for i, c in enumerate(contacts):
            if c is None:
                continue
            tag = ModeEvent("slip" if c.slip is None else "stick", i)
            if self.value(tag, ev) > (arm if tag.kind == "slip" else 0.0):
                out.append(tag)
        return out

    def value(self, tag: ModeEvent, ev) -> float:
        kind, i = tag.kind, tag.sole
        c = ev.contacts[i]
        if kind == "slip":
            return stick_margin(c, ev.reactions[i].F, self.friction, self.radius(c, i))
        rows = ev.rows[i].all_rows
        w = tangential(c, rows.s_dot, self.radius(c, i))
        return float(w @ np.asarray(c.slip)) + self.STOP_OFFSET

    def slipping(self, contact: SoleContact, i: int, ev, reason: str) -> tuple[SoleContact, dict]:
        """The contact sliding in the direction its tangential reaction would push it."""
        f = self.tangential_reaction(contact, i, ev)
        norm = float(np.linalg.norm(f))
        d = -f / norm if norm > 0 else np.zeros_like(f)
        normal = float(ev.reactions[i].F[NORMAL_ROW])
        return replace(contact, slip=tuple(float(x) for x in d)), {
            "reason": reason, "direction": d.round(6).tolist(),
            "ratio": norm / normal if normal > 0 else math.inf}

    def consistent(self, contact: SoleContact, i: int, ev, tol: float):
        """(the contact slipping, log detail) if a sticking contact slips in the modes of all
        contacts solved with the dynamics (friction_solve.py), else None."""
        if contact.slip is not None:
            return None
        j, solution = self.joint_mode(i, ev, tol)
        if solution is None or solution.modes[j] == "stick":
            return None
        d = solution.directions[j]
        f = self.tangential_reaction(contact, i, ev)
        normal = float(ev.reactions[i].F[NORMAL_ROW])
        return replace(contact, slip=tuple(float(x) for x in d)), {
            "reason": "it slips in the contact modes solved with the dynamics"
                      + ("" if solution.consistent else " (no split of the modes is consistent; the least "
                                                        "inconsistent one)"),
            "direction": d.round(6).tolist(), "ratio": float(np.linalg.norm(f)) / normal if normal > 0 else math.inf}

    def force_tolerance(self) -> float:
        return 1e-9 * self.model.total_mass * GRAVITY

    def joint_mode(self, i: int, ev, tol: float):
        """(contact i's index in the solution, the modes of every contact of `ev` solved together),
        or (None, None) when every sticking contact is clearly inside its cone and none slips from
        rest (the evaluation's own all-stick solution is then the answer). Solved once per
        evaluation."""
        arm = tol * 1e-3
        at_rest = [k for k, c in enumerate(ev.contacts) if c is not None and ev.reactions[k] is not None
                   and (c.slip is None or self.slip_speed(c, k, ev)[1] <= friction_solve.REST_SPEED
                        or self.creeping(c, k, ev))]
        if all(ev.contacts[k].slip is None and self.value(ModeEvent("slip", k), ev) > arm for k in at_rest):
            return None, None
        cached = getattr(self, "_joint", None)
        if cached is None or cached[0] is not ev:
            index, blocks, W, y0 = friction_solve.contact_blocks(self, ev)
            cached = self._joint = (ev, index, friction_solve.solve_modes(W, y0, blocks, force_tolerance=tol, arm=arm))
        return cached[1].get(i), cached[2]

    def slip_speed(self, contact: SoleContact, i: int, ev) -> tuple[np.ndarray, float]:
        rows = ev.rows[i].all_rows
        w = tangential(contact, rows.s_dot, self.radius(contact, i))
        return w, float(np.linalg.norm(w))

    def absorbable_speed(self, step: float) -> float:
        """The slip speed (m/s) friction can take from a sticking contact within `step` (s):
        mu_s g step, the jump of an object's velocity at new inputs that it absorbs."""
        return self.friction.static * GRAVITY * step

    def moving(self, contact: SoleContact, i: int, ev, absorbed: float = 0.0):
        """(the contact slipping, log detail) if a sticking contact's point already slides
        relative to the object (an initial or restored state with a tangential velocity) faster
        than `absorbed` (m/s), else None: it slips in the direction of its velocity instead of
        having it projected away."""
        if contact.slip is not None:
            return None
        w, speed = self.slip_speed(contact, i, ev)
        if speed <= max(self.TURN_SPEED, absorbed):
            return None
        d = w / speed
        return replace(contact, slip=tuple(float(x) for x in d)), {
            "reason": "the contact point slides relative to the object", "direction": d.round(6).tolist(),
            "speed": speed}

    def normal_compliance(self, i: int, ev) -> float:
        """J_n H^-1 G_n^T of a slipping contact's normal row: the normal acceleration per unit
        normal force. Not positive: pushing harder accelerates the sole into the surface, no
        normal force is consistent (Painleve's paradox)."""
        rows = ev.rows[i]
        n = normal_row(rows)
        return float(rows.J[n] @ np.linalg.solve(ev.H, rows.G[n]))

    def on_event(self, tag: ModeEvent, contact: SoleContact, ev):
        i = tag.sole
        if tag.kind == "slip":
            new, detail = self.slipping(contact, i, ev, "the tangential reaction reached the friction cone")
            return new, "slip", detail
        w, speed = self.slip_speed(contact, i, ev)
        if speed > self.TURN_SPEED:  # only the slip's direction turned away from the stored one
            return replace(contact, slip=tuple(float(x) for x in w / speed)), None, {}
        return new_contact(ev.feet[i], contact.corners, ev.obj), "stick", {}  # sticks where it is

    def refresh(self, contact: SoleContact, i: int, ev) -> SoleContact | None:
        """A slipping contact's stored direction set to that of its slip velocity (so that the
        'stick' event watches the slip as it is now), if they differ."""
        if contact.slip is None:
            return None
        w, speed = self.slip_speed(contact, i, ev)
        if speed <= friction_solve.REST_SPEED or self.creeping(contact, i, ev):  # at rest: solved with the dynamics
            j, solution = self.joint_mode(i, ev, self.force_tolerance())
            if solution is None or solution.modes[j] != "slip":
                return None
            return _turned(contact, solution.directions[j])
        if speed <= self.TURN_SPEED:
            return None
        return _turned(contact, w / speed)

    def paradox(self, contact: SoleContact, i: int, ev) -> str | None:
        """Why a slipping contact has no consistent normal force (Painleve), or None."""
        if contact.slip is None:
            return None
        compliance = self.normal_compliance(i, ev)
        if compliance > 0:
            return None
        return (f"Painleve's paradox at {self.model.soles[i].name}: while it slips with "
                f"mu_k = {self.friction.kinetic}, pushing on it accelerates it into the surface "
                f"(normal compliance {compliance:.3g} <= 0), so no normal force is consistent with rigid sliding")

    def impact_mode(self, contact: SoleContact, i: int, rows_full: ConstraintRows, P: np.ndarray,
                    tol: float) -> SoleContact | None:
        """A sticking contact whose impact impulse P (its full rows) lies outside the static
        cone slides through the impact instead: the friction impulse mu_k P_n against the
        direction the sticking impulse would have pushed [choice]."""
        if contact.slip is not None:
            return None
        rho = self.radius(contact, i)
        if stick_margin(contact, P, self.friction, rho) >= -tol:
            return None
        p_t = tangential(contact, P, 1.0 / rho if rho > 0 else 0.0)
        return replace(contact, slip=tuple(float(x) for x in -p_t / np.linalg.norm(p_t)))

    def impact_modes(self, contacts, rows: dict, H: np.ndarray, target: np.ndarray, tol: float):
        """Moreau's impact law on the friction ellipsoid, solved as the dynamics' modes are
        (friction_solve.solve_modes) with impulses for the forces and the rows' velocities after
        the impact for their accelerations: through the impact a contact sticks (its slip velocity
        after it zero, its impulse inside the static cone) or slides with the friction impulse
        mu_k P_n against its slip velocity after it (maximal dissipation), whatever it did before.
        See ContactMode.impact_modes."""
        from scipy.linalg import cho_factor, cho_solve

        order = sorted(contacts)
        blocks, start = [], 0
        for i in order:
            k = torsion_row(contacts[i], rows[i])
            rho = self.radius(contacts[i], i) if k is not None else 0.0
            blocks.append(friction_solve.ContactBlock(start, len(rows[i].A), (0, 1) if k is None else (0, 1, k), rho,
                                                      self.friction.static, self.friction.kinetic))
            start += len(rows[i].A)
        J = np.vstack([rows[i].J for i in order])
        W = J @ cho_solve(cho_factor(H), J.T)
        solution = friction_solve.solve_modes(W, -target, blocks, force_tolerance=tol, arm=0.0,
                                              acceleration_tolerance=IMPACT_SPEED_TOLERANCE)
        after = {i: replace(contacts[i], slip=None if mode == "stick" else tuple(float(x) for x in d))
                 for i, mode, d in zip(order, solution.modes, solution.directions)}
        return solution.F, after, solution.consistent

    def carry(self, old: SoleContact | None, new: SoleContact | None) -> SoleContact | None:
        """A contact that changes character while it slips goes on slipping the same way."""
        if old is None or new is None or old.slip is None:
            return new
        d = np.zeros(3 if new.character in (Character.FULL, Character.EDGE) else 2)
        d[:2] = old.slip[:2]
        if len(old.slip) == 3 and len(d) == 3:
            d[2] = old.slip[2]
        norm = float(np.linalg.norm(d))
        return replace(new, slip=tuple(float(x) for x in d / norm)) if norm > 0 else new
