"""Coulomb friction at the rigid sole contacts: the stick and slip modes (docs/method.md §8).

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

from .contact import Character, ConstraintRows, SoleContact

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
    return len(rows.A) - 1 if contact.character in (Character.FULL, Character.EDGE) else None


def tangential(contact: SoleContact, rows: ConstraintRows, values: np.ndarray, rho: float) -> np.ndarray:
    """The generalised tangential vector (x, y, rho * normal rotation) of row values (a slip
    velocity from s_dot) or (x, y, torque / rho) of a reaction: pass `rho` or 1/rho."""
    k = torsion_row(contact, rows)
    if k is None or rho == 0:
        return np.array([values[0], values[1]])
    return np.array([values[0], values[1], rho * values[k]])


def stick_margin(contact: SoleContact, rows: ConstraintRows, F: np.ndarray, friction: Friction, rho: float) -> float:
    """mu_s F_n - |f| of a sticking contact's reaction F (its full rows): >= 0 inside the cone."""
    f = tangential(contact, rows, F, 1.0 / rho if rho > 0 else 0.0)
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


def slip_direction(contact: SoleContact, rows_full: ConstraintRows, rho: float, speed_floor: float = 1e-9):
    """(unit slip direction, slip speed |w|): from the relative velocity when it is clearly
    nonzero, else the direction stored in the contact when it began to slip."""
    w = tangential(contact, rows_full, rows_full.s_dot, rho)
    speed = float(np.linalg.norm(w))
    if speed > speed_floor or contact.slip is None:
        return (w / speed if speed > 0 else np.zeros_like(w)), speed
    return np.asarray(contact.slip, dtype=float), speed
