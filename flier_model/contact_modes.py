"""The declared interface of a contact mode, and the typed tags of the simulation's events.

A contact mode (Coulomb stick/slip, friction.py; the soft contact of the body, soft_contact.py;
a new one in its own module) says, in one class, what it adds to the rigid sole contact of the
paper (contact.py), after Drake's DiscreteUpdateManager and Simbody's contact elements:

    rows            the constraint rows of a sole contact in this mode (freed, transformed)
    applied_force   a generalised force known before the solve (like the joint torques)
    kernel_covers   whether the compiled kernel evaluates this mode (else the Python reference)
    kernel_slip     what the kernel needs of a contact this mode has slip (its radius, mu_k)
    event_tags      the witness functions it arms now, each a `ModeEvent` of one of its `kinds`,
    value           with their values, and what happens at one (`on_event`)
    consistent, refresh, paradox, stopping, moving, absorbable_speed   its consistency
                    when the simulator settles the contact set
    impact_mode     its contact through an impact
    impact_modes    the modes of every contact through an impact solved with its impulses
    carry           what a contact keeps when it changes character

Every method has a default that leaves the paper's contact as it is, so a mode overrides only
what it changes. The simulator (simulator.py) asks its modes generically and hands each event
back to the mode that owns its kind: adding a mode adds no branch there.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from .contact import ConstraintRows, FootKinematics, SoleContact
from .objects import ObjectKinematics


# -- event tags -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Touch:
    """A free corner of a sole reaches the support (an impact). `offset` (m) is added to its gap
    function so that it starts above zero after a bounce (Simulator._touch_offset)."""

    sole: int
    corner: int
    offset: float = 0.0


@dataclass(frozen=True)
class LiftOff:
    """The normal reaction of a sole in contact reaches zero."""

    sole: int


@dataclass(frozen=True)
class CopAtBoundary:
    """The CoP of a sole reaches a boundary: edge `boundary` of a FULL contact (front, right,
    rear, left), or the end of an EDGE contact (0: towards corner b, 1: towards corner a)."""

    sole: int
    boundary: int


@dataclass(frozen=True)
class StopCondition:
    """The caller's stop function (Simulator.advance(stop=...)) reaches zero."""


@dataclass(frozen=True)
class ModeEvent:
    """An event of a contact mode: `kind` is one of the owning mode's `kinds`."""

    kind: str
    sole: int


EventTag = Union[Touch, LiftOff, CopAtBoundary, StopCondition, ModeEvent]


# -- what a mode is asked ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ForceInputs:
    """What an applied force may depend on at one instant (world axes; the kinematics of `data`
    are done: forwardKinematics(q, v), computeJointJacobians, frame placements)."""

    data: object                      # pin.Data
    obj: ObjectKinematics
    v: np.ndarray
    contacts: Sequence[SoleContact | None]
    feet: Sequence[FootKinematics]
    compliant: frozenset
    walls: tuple
    support: object                   # objects.SupportRegion


class ContactMode:
    """A contact mode: see the module's docstring. Subclasses override what they change."""

    kinds: tuple[str, ...] = ()

    def rows(self, contact: SoleContact, rows: ConstraintRows, i: int) -> ConstraintRows:
        """Sole i's constraint rows in this mode (default: as they are)."""
        return rows

    def applied_force(self, inputs: ForceInputs) -> np.ndarray | None:
        """The generalised force (nv) this mode applies, or None."""
        return None

    def kernel_covers(self, contacts: Sequence[SoleContact | None], walls: tuple) -> bool:
        """Whether the compiled kernel evaluates this mode for this contact set (default: only a
        mode that changes nothing the kernel computes may keep the default True)."""
        return True

    def kernel_slip(self, contact: SoleContact, i: int) -> tuple[float, float] | None:
        """(rho, mu_k) if this mode has sole i's contact slip with friction.slip_rows' rows (the
        kernel evaluates those; default None: the contact keeps its no-slip rows in this mode)."""
        return None

    def event_tags(self, contacts, ev, arm: float) -> list[ModeEvent]:
        """The events armed now (only while their function is clearly above `arm`)."""
        return []

    def value(self, tag: ModeEvent, ev) -> float:
        """The event function of `tag` at the evaluation `ev` (falls through zero at the event)."""
        raise NotImplementedError(f"{type(self).__name__} arms no events, so it has no event function "
                                  f"for {tag}")

    def on_event(self, tag: ModeEvent, contact: SoleContact, ev):
        """(the contact after the event, the event-log kind or None, log detail)."""
        raise NotImplementedError(f"{type(self).__name__} arms no events, so it cannot handle {tag}")

    def consistent(self, contact: SoleContact, i: int, ev, tol: float):
        """(the contact in its consistent mode, log detail) if it is not consistent now, else None."""
        return None

    def refresh(self, contact: SoleContact, i: int, ev) -> SoleContact | None:
        """The contact with its mode data brought up to date (not logged), or None."""
        return None

    def paradox(self, contact: SoleContact, i: int, ev) -> str | None:
        """Why no mode of this contact is consistent (the sole then goes compliant), or None."""
        return None

    def stopping(self, contact: SoleContact, i: int, ev):
        """(the contact at rest, log detail) if a moving contact of this mode comes to rest at a
        settle though no event of the mode fell through zero (new inputs then restart the
        integration instead of going on), else None."""
        return None

    def moving(self, contact: SoleContact, i: int, ev, absorbed: float = 0.0):
        """(the contact, log detail) if a contact at rest in this mode already moves, else None."""
        return None

    def absorbable_speed(self, step: float) -> float:
        """A velocity jump (m/s) of the object at new inputs that a contact absorbs in `step` (s)."""
        return 0.0

    def impact_mode(self, contact: SoleContact, i: int, rows_full: ConstraintRows, P: np.ndarray,
                    tol: float) -> SoleContact | None:
        """The contact's mode through an impact with impulse P on its full rows, if it changes."""
        return None

    def impact_modes(self, contacts, rows: dict, H: np.ndarray, target: np.ndarray, tol: float):
        """The impulse and modes of an impact solved together (contact_solve.consistent_impact): for
        the contacts `contacts` (sole -> contact, their sticking `rows`, stacked in sole order),
        whose rows' velocities must jump by `target`, (P on the stacked rows, sole -> the contact in
        its mode after the impact, whether the modes are consistent), or None when this mode
        does not change the sticking impulse (default)."""
        return None

    def carry(self, old: SoleContact | None, new: SoleContact | None) -> SoleContact | None:
        """The new contact of a sole that changes character, with what it keeps of the old one."""
        return new


def rows_in_modes(modes: Sequence[ContactMode], contact: SoleContact, rows: ConstraintRows, i: int) -> ConstraintRows:
    """Sole i's rows after every mode."""
    for mode in modes:
        rows = mode.rows(contact, rows, i)
    return rows


def modes_cover(modes: Sequence[ContactMode], contacts, walls: tuple) -> bool:
    """Whether the compiled kernel evaluates every mode for this contact set."""
    return all(mode.kernel_covers(contacts, walls) for mode in modes)
