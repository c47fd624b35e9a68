"""The contact automaton: what happens at the simulation's events, and the consistency of its
contact set (docs/method.md §§3-9). It changes the state (`SimulationState`) only at events and
restarts; between them the event integrator runs (simulator.py drives both).

    handle     an event: an impact at a touch-down, lift-off, the CoP reaching an edge or a
               corner, a contact mode's event (handed to the mode that owns it), the stop
    settle     the contact set made consistent at force level, drift projected away
    impact     the plastic impact (19)+(21) with every sole that touches (contact_solve.py)

A contact with no consistent rigid mode goes on in compliant contact when the body has soft
contact, else the simulation stops: the state's `stopped` status says why.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .contact import (
    Character,
    SoleContact,
    corner_normal_accelerations,
    corner_normal_velocities,
    new_contact,
    whole_sole_on_surface,
)
from .contact_modes import EventTag, LiftOff, ModeEvent, StopCondition, Touch
from .contact_solve import (
    PUSHED_IN,
    consistent_contact_set,
    consistent_corners,
    corners_at_surface,
    corners_resting,
    plastic_impact,
    project,
)
from .dynamics import Evaluation
from .model import CORNER_NAMES, EDGE_NAMES
from .objects import ContactObject
from .spatial import GRAVITY

if TYPE_CHECKING:  # the simulator imports this module
    from .simulator import JointReference


@dataclass
class EventRecord:
    """One entry of the event log."""

    t: float
    kind: str
    sole: str
    before: Character
    after: Character
    detail: dict = field(default_factory=dict)

    def describe(self) -> str:
        return f"t={self.t:.9f} s  {self.kind:11s} {self.sole:12s} {self.before.name} -> {self.after.name}"



# SimulatorStatus.reason
REACHED_END, STOP_CONDITION, NO_CONSISTENT_CONTACT = "end time", "stop condition", "no consistent contact"


@dataclass(frozen=True)
class SimulatorStatus:
    """Why `advance` returned (after Drake's SimulatorStatus): `reason` one of REACHED_END,
    STOP_CONDITION, NO_CONSISTENT_CONTACT; `time` (s) where; `message` what to tell a user."""

    reason: str
    time: float
    message: str

    @property
    def stopped(self) -> bool:
        """Whether the simulation stopped for good (a stop condition or no way on)."""
        return self.reason != REACHED_END


@dataclass
class SimulationState:
    """Everything the automaton evolves, and the inputs it runs with (the evaluator reads them).

    t (s), q, v (Pinocchio coordinates); obj, reference: the inputs; contacts: per sole;
    compliant: soles in compliant contact; bounced: soles a bounce released at the last impact;
    stopped: the status once the simulation has stopped, else None; horizon (s), first_step (s):
    the bound and first step of the next restart for new inputs (`Simulator.set_inputs`);
    settled: (instant, the contact configurations the settles at it went through), the memory
    that finds a cycle across restarts at one instant (`ContactAutomaton.settle`); handed_off:
    (sole, time) of each sole the automaton handed to compliant contact and still there (not one
    compliant by the settings), for `ContactAutomaton._back_to_rigid`."""

    t: float
    q: np.ndarray
    v: np.ndarray
    obj: ContactObject
    reference: JointReference
    contacts: list = field(default_factory=list)
    compliant: frozenset = frozenset()
    bounced: frozenset = frozenset()
    events: list = field(default_factory=list)
    impacts: list = field(default_factory=list)
    stopped: SimulatorStatus | None = None
    horizon: float = np.inf
    first_step: float | None = None
    settled: tuple = (None, frozenset())
    handed_off: tuple = ()


class StateField:
    """A Simulator attribute that is its state's field of the same name."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, sim, owner=None):
        return self if sim is None else getattr(sim.state, self.name)

    def __set__(self, sim, value):
        setattr(sim.state, self.name, value)


class ContactAutomaton:
    """The events and consistency of one simulation's contacts (see the module's docstring).

    Args:
        model, settings: the flier and the simulation's Settings.
        state: the simulation's state, changed here.
        evaluator: its evaluations (evaluator.py).
        modes: the contact modes beyond the paper's contact; `soft`, `friction` as Simulator's.
    """

    t, q, v, obj, contacts, compliant, events, impacts = (StateField() for _ in range(8))

    def __init__(self, model, settings, state: SimulationState, evaluator, modes, *, soft, friction):
        self.model, self.settings, self.state, self.evaluator = model, settings, state, evaluator
        self.modes, self.soft, self.friction = list(modes), soft, friction
        self._mode_of = {kind: mode for mode in self.modes for kind in mode.kinds}

    def mode_of(self, tag: ModeEvent):
        """The contact mode that owns an event of its kind."""
        return self._mode_of[tag.kind]

    def current(self) -> Evaluation:
        """The evaluation at the current state (the kernel's where it applies)."""
        return self.evaluator.evaluate(self.t, self.q, self.v)

    def stop_crawling(self, integ) -> bool:
        """The integration crawls (integ.CRAWL_STEPS accepted steps within CRAWL_SPAN) while rigid
        contacts slip: a slip whose direction the coupled dynamics do not follow (the stored
        direction against a velocity that nears zero sideways; docs/method.md §9). Those soles go
        on in compliant contact when the body has soft contact [choice, as for a chatter]; a
        crawl without a slipping contact is left to run (stiff soft contact is slow, not wrong).
        Returns whether a sole changed (the integration then restarts)."""
        slipping = [i for i, c in enumerate(self.contacts) if c is not None and c.slip is not None]
        for i in slipping:
            self._resolve_paradox(i, self.contacts[i], f"the integration crawls ({integ.CRAWL_STEPS} steps "
                                  f"within {integ.CRAWL_SPAN} s) while the sole slips: no slip direction the "
                                  "dynamics follow", kind="compliant")
        return bool(slipping)

    STUCK_EVENTS = 12
    STUCK_TIME = 1e-5  # s: a corner dragged on the surface by a no-slip contact re-touches every 2e-7 s

    def stop_if_stuck(self) -> None:
        """Contact changes that repeat at one instant or nearly (STUCK_EVENTS within STUCK_TIME),
        release and re-touch alternating: without friction the contact would have to slide (a
        tangential reaction without a normal one), with it no mode of the rigid contact is
        consistent. With friction, the soles' contact sets and modes are first chosen together at
        the changes' accumulation point (`_settle_jointly`). If none is consistent (Painleve's
        paradox of the soles together, a "painleve" entry), or the changes go on after that
        choice (a "compliant" entry), the sole goes on in compliant contact when the body has
        soft contact [choice], else the run stops; it comes back to rigid contact once it rests
        on its spheres (`_back_to_rigid`). The log says which and why."""
        recent = self.events[-self.STUCK_EVENTS:]
        if not (len(recent) == self.STUCK_EVENTS and recent[-1].t - recent[0].t < self.STUCK_TIME):
            return
        # the sole of the latest change (a cycle's "held" entry names none: it was the end of the
        # 10-minute run of the 1.60 m woman in beam seas at 440.39 s, a KeyError inside the FMU)
        soles = [e.sole for e in reversed(recent) if e.sole]
        if not soles:
            return
        i = self.model.sole_index[soles[0]]
        if self.friction is None:
            self._resolve_paradox(i, self.contacts[i], "contact cannot continue without sliding (tangential "
                                  "reaction with zero normal reaction), which the no-slip contact does not model",
                                  kind="compliant")
            return
        if any(e.detail.get("jointly") for e in recent):
            self._resolve_paradox(i, self.contacts[i], "no consistent rigid contact: release and re-touch go on "
                                  f"within {self.STUCK_TIME} s after the soles' joint choice", kind="compliant")
            return
        choices = self._settle_jointly()
        if choices is None:
            self._resolve_paradox(i, self.contacts[i], "no consistent rigid contact: release and re-touch alternate "
                                  f"within {self.STUCK_TIME} s", kind="compliant")
        elif choices:
            self._resolve_paradox(i, self.contacts[i], f"Painleve's paradox of the soles together: none of the "
                                  f"{choices} choices of their contact sets and friction modes is consistent with the "
                                  "dynamics (rigid contact with Coulomb friction has no solution here)")

    def _settle_jointly(self) -> int | None:
        """The accumulation point of a see-saw between the soles (each slow slap of one tipping
        the other onto an edge, at impacts ever smaller and closer, a Zeno sequence; the 1.80 m
        man in sea state 5 at 14.92 s): every corner at the surface slower than settle_speed
        comes to rest together (the plastic impact of the sequence's remainder: the H-metric
        projection onto all of them) and the contact sets and friction modes of all soles are
        chosen together at force level (contact_solve.consistent_contact_set), where the
        settle changes one sole at a time and carries a slip that the corners' rest has ended.
        Returns 0 if a consistent choice was found and taken, else the number of choices tried
        (none consistent), or None if no corner is at the surface."""
        st = self.state
        ev = self.current()
        # the corners at the surface slower than settle_speed (a slower impact ends rocking), moving
        # away too: the sequence's own corners, which it brings to rest in its limit
        at_rest = [new_contact(ev.feet[i], corners, ev.obj) if corners and i not in st.compliant else None
                   for i, corners in enumerate(self._slow_corners(ev, i) for i in range(len(st.contacts)))]
        if all(c is None for c in at_rest):
            return None
        q, v = project(self.model, self.evaluator.data, self.modes, st.q, st.v, at_rest, st.obj.motion.at(st.t))
        rested = self.evaluator.reference(st.t, q, v, at_rest)
        chosen, tried = consistent_contact_set(self.settings, self.modes,
                                               lambda trial: self.evaluator.reference(st.t, q, v, trial), rested,
                                               at_rest, st.compliant, st.obj.support, self.force_tolerance())
        if chosen is None:
            return tried
        before = [c.character if c is not None else Character.NONE for c in st.contacts]
        st.q, st.v, st.contacts = q, v, chosen
        for i, c in enumerate(chosen):
            if i not in st.compliant:
                self._log("settle", i, before[i], jointly=True, slipping=c is not None and c.slip is not None,
                          reason="contact changes repeat at one instant: all corners at the surface brought to "
                                 "rest and every sole's contact set and friction mode chosen together")
        self._project()
        return 0

    def _slow_corners(self, ev: Evaluation, i: int) -> frozenset[int]:
        vn = corner_normal_velocities(ev.feet[i], ev.obj, ev.v)
        return frozenset(k for k in corners_at_surface(self.settings, self.obj.support, ev, i)
                         if abs(vn[k]) < self.settings.settle_speed)

    def handle(self, tag: EventTag) -> None:
        if isinstance(tag, StopCondition):
            self.state.stopped = SimulatorStatus(STOP_CONDITION, self.t, "stop condition")
            self.events.append(EventRecord(self.t, "stop", "", Character.NONE, Character.NONE))
            return
        if isinstance(tag, Touch):
            self._impact()
            return
        i = tag.sole
        c = self.contacts[i]
        if isinstance(tag, ModeEvent):
            self.contacts[i], logged, detail = self.mode_of(tag).on_event(tag, c, self.current())
            if logged:
                self._log(logged, i, c.character, **detail)
            return
        if isinstance(tag, LiftOff):
            self._change(i, frozenset(), "lift-off")
        elif c.character == Character.FULL:  # the CoP reached edge k
            k = tag.boundary
            self._change(i, frozenset([k, (k + 1) % 4]), "to-edge", edge=EDGE_NAMES[k])
        else:  # the CoP reached the end of the edge: corner b (boundary 0) or a (boundary 1)
            a, b = c.edge_corners()
            corner = b if tag.boundary == 0 else a
            self._change(i, frozenset([corner]), "to-corner", corner=CORNER_NAMES[corner])

    def _change(self, i: int, corners: frozenset[int], kind: str, **detail) -> bool:
        """Give sole i the corner set `corners`, unless a corner it releases would be pushed into
        the surface at once (without friction the change would need sliding; with it, that mode
        of the smaller set is not consistent either): the contact is then held. Returns whether
        the change was made."""
        c = self.contacts[i]
        before = c.character if c is not None else Character.NONE
        ev = self.current()
        obj = ev.obj
        trial = list(self.contacts)
        trial[i] = new_contact(ev.feet[i], corners, obj) if corners else None
        for mode in self.modes:
            trial[i] = mode.carry(c, trial[i])
        released = ((c.corners - corners) & corners_resting(self.settings, self.obj.support, ev, i)
                    if c is not None and corners else frozenset())
        if released:
            ev_trial = self.evaluator.reference(self.t, self.q, self.v, trial)
            acc = corner_normal_accelerations(ev_trial.feet[i], obj, ev_trial.v, ev_trial.a)
            if min(acc[k] for k in released) < PUSHED_IN:
                why = ("needs sliding, which the no-slip contact does not model" if self.friction is None else
                       "no contact set with that corner released is consistent in the contact's friction mode")
                self.events.append(EventRecord(self.t, "held", self.model.soles[i].name, before, before,
                                               {"instead_of": kind, "reason": "a released corner would be pushed "
                                                f"into the surface ({why})", **detail}))
                return False
        self.contacts[i] = trial[i]
        self._log(kind, i, before, **detail)
        return True

    def _log(self, kind: str, i: int, before: Character, **detail) -> None:
        c = self.contacts[i]
        after = c.character if c is not None else Character.NONE
        self.events.append(EventRecord(self.t, kind, self.model.soles[i].name, before, after, detail))

    # -- contact consistency ---------------------------------------------------------------
    def touching_contacts(self) -> list[SoleContact | None]:
        """Contacts of the soles whose corners touch the support at the current state."""
        ev = self.evaluator.reference(self.t, self.q, self.v, [None] * len(self.model.soles))
        return [new_contact(fk, corners, ev.obj) if corners else None for fk, corners in
                ((fk, corners_at_surface(self.settings, self.obj.support, ev, i) if i not in self.compliant
                  else frozenset()) for i, fk in enumerate(ev.feet))]

    def force_tolerance(self) -> float:
        return 1e-9 * self.model.total_mass * GRAVITY

    def project(self) -> None:
        """Newton projection of q onto s^c = 0 and H-metric projection of v onto s_dot^c = 0 (the
        restart's drift correction, alone: Simulator.set_inputs' continuation)."""
        self._project()

    def _project(self) -> None:
        """Newton projection of q onto s^c = 0 and H-metric projection of v onto s_dot^c = 0."""
        st = self.state
        t = st.t
        st.q, st.v = project(self.model, self.evaluator.data, self.modes, st.q, st.v, st.contacts,
                             st.obj.motion.at(t), compiled=lambda q, v: self.evaluator.compiled(t, q, v))

    SAME_INSTANT = 1e-9  # s [choice]: settles this close in time are at one instant

    def settle(self) -> None:
        """Project drift away and make the contact set consistent at force level: release a
        pulling contact, turn a CoP outside the sole into an edge or corner contact, and add a
        corner at the surface that is pushed into it."""
        # A cycle can span restarts at one instant (a settle ends in a carried slip whose 'stick'
        # event fires at once, and the next settle starts over): the configurations are
        # remembered while the time stands within SAME_INSTANT.
        self._back_to_rigid()
        at, seen = self.state.settled
        seen = set(seen) if at is not None and abs(self.t - at) <= self.SAME_INSTANT else set()
        self.state.settled = (self.t, seen)
        self._slip_moving_contacts()
        self._stop_creeping_contacts()
        seen.add(self._configuration())
        for _ in range(12):
            self._project()
            before = list(self.contacts)
            ev = self.current()
            changed = False
            tol = self.force_tolerance()
            for i, (c, r) in enumerate(zip(self.contacts, ev.reactions)):
                if c is None:
                    continue
                proposal = consistent_corners(c, r.normal, r.margins, tol)
                if proposal != c.corners:
                    changed |= self._change(i, proposal, "lift-off" if not proposal else "settle")
                    continue
                joining = corners_resting(self.settings, self.obj.support, ev, i) - c.corners
                if joining:
                    acc = corner_normal_accelerations(ev.feet[i], ev.obj, ev.v, ev.a)
                    joining = frozenset(k for k in joining if acc[k] < PUSHED_IN)
                    if joining:
                        changed |= self._change(i, c.corners | joining, "settle")
                        continue
                changed |= self._settle_modes(i, c, ev, tol)
                if self.state.stopped is not None:
                    return
            if not changed:
                return
            if self._configuration() in seen:
                # The changes go round in a cycle (EDGE -> CORNER because the CoP is beyond the
                # edge's end, CORNER -> EDGE because the released corner is pushed back in):
                # no set of these is consistent; keep the larger one and say so.
                self.contacts = [max(pair, key=lambda x: len(x.corners) if x is not None else -1)
                                 for pair in zip(self.contacts, before)]
                self.events.append(EventRecord(self.t, "held", "", Character.NONE, Character.NONE,
                                               {"reason": "the contact changes go round in a cycle; the larger "
                                                "contact set is kept"}))
                self._project()
                return
            seen.add(self._configuration())
        raise RuntimeError(f"no consistent contact set found at t = {self.t} s")

    RIGID_AGAIN_AFTER = 0.1  # s [choice]: a sole handed to compliant contact is tried on rigid contact again after this
    # m/s [choice]: corners this slow rest on their spheres (a sole on them rocks at mm/s on a deck
    # at sea); the projection onto the rigid contact is the plastic impact of that motion
    RESTING_ON_SPHERES = 0.01

    def _back_to_rigid(self) -> None:
        """A sole the automaton handed to compliant contact (not one compliant by the simulator's
        settings) goes back to rigid contact at a restart RIGID_AGAIN_AFTER or more after its
        hand-off, once it rests on its spheres: three or more corners at or below the surface,
        each slower than RESTING_ON_SPHERES. Its whole-sole contact is anchored flat on the
        surface and the projection lifts it there (the spheres' penetration, logged); the settle
        that follows makes the set consistent as after any change. Without this a hand-off lasted to the run's
        end, every step stiff on the spheres (10 s of wall per simulated second for the man at
        sea) and the rigid contact's events, which the MII counts read, gone."""
        st = self.state
        ev = None
        for i, since in st.handed_off:
            if st.t - since < self.RIGID_AGAIN_AFTER:
                continue
            ev = ev or self.evaluator.reference(st.t, st.q, st.v)
            corners = corners_at_surface(self.settings, st.obj.support, ev, i)
            if len(corners) < 3:
                continue
            speeds = np.abs(corner_normal_velocities(ev.feet[i], ev.obj, ev.v)[sorted(corners)])
            if np.max(speeds) >= self.RESTING_ON_SPHERES:
                continue
            depth = -float(np.min(ev.gaps[i][sorted(corners)]))
            st.compliant = st.compliant - {i}
            st.handed_off = tuple(pair for pair in st.handed_off if pair[0] != i)
            st.contacts[i] = whole_sole_on_surface(ev.feet[i], corners, ev.obj)
            self._project()
            self.events.append(EventRecord(st.t, "rigid", self.model.soles[i].name, Character.NONE,
                                           st.contacts[i].character,
                                           {"reason": "the sole rests on its spheres: back to rigid contact",
                                            "lifted": depth, "corner_speed": float(np.max(speeds))}))
            ev = None

    def _stop_creeping_contacts(self) -> None:
        """A moving contact that comes to rest in its mode without an event (a slip creeping in
        Karnopp's stiction band, friction.STICTION_SPEED) is set at rest; the rounds below keep
        it there where that is consistent. Not at an impact's instant: Moreau's law has just
        chosen each contact's mode through it (a contact slides through with a residual slip).
        Before the cycle watch: a contact that cannot stay at rest goes back to its mode once,
        not round a cycle; after the moving contacts' check, which would find it moving (the
        rounds' projection takes its creep)."""
        impacts = self.state.impacts
        if not self.modes or (impacts and impacts[-1].t == self.t):  # the impact law chose the modes now
            return
        ev = self.current()
        for i, c in enumerate(self.contacts):
            for mode in self.modes:
                got = mode.stopping(c, i, ev) if c is not None else None
                if got is not None:
                    self.contacts[i], detail = got
                    self._log("stick", i, c.character, **detail)
                    break

    def _slip_moving_contacts(self) -> None:
        """A contact at rest in its mode whose point moves (before the projection would zero it)
        changes mode (a sticking contact slips).

        At new inputs (a co-simulation step's hold, `set_inputs`) the object's velocity jumps by
        the old hold's error, O(h^2) for a second-order hold: a sticking contact absorbs the jump
        (the projection) when friction could have given it over the step, a slip speed up to
        mu_s g h [choice], instead of slipping at every communication point."""
        if not self.modes:
            return
        ev = self.current()
        horizon = self.state.horizon
        step = horizon - self.t if np.isfinite(horizon) else 0.0
        for i, c in enumerate(self.contacts):
            for mode in self.modes:
                got = mode.moving(c, i, ev, absorbed=mode.absorbable_speed(step)) if c is not None else None
                if got is not None:
                    self.contacts[i], detail = got
                    self._log("slip", i, c.character, **detail)

    def _configuration(self):
        return tuple((c.corners, c.slip is None) if c is not None else None for c in self.contacts)

    def _settle_modes(self, i: int, c: SoleContact, ev: Evaluation, tol: float) -> bool:
        """The contact modes' consistency (the modes of every contact solved with the dynamics:
        a contact that cannot stick slips; a slip's direction follows its velocity); a contact
        with no consistent mode at all (Painleve) is handed to compliant contact [choice], which
        always has a solution."""
        for mode in self.modes:
            paradox = mode.paradox(c, i, ev)
            if paradox is not None:
                self._resolve_paradox(i, c, paradox)
                return True
            proposal = mode.consistent(c, i, ev, tol)
            if proposal is not None:
                self.contacts[i], detail = proposal
                self._log("slip", i, c.character, **detail)
                return True
            turned = mode.refresh(c, i, ev)
            if turned is not None:  # the same mode, a new direction (solved with every contact's mode):
                self.contacts[i] = turned  # not a change of the contact set (no second settle round)
        return False

    def _resolve_paradox(self, i: int, c: SoleContact | None, message: str, kind: str = "painleve") -> None:
        """Sole i has no consistent rigid contact: it goes on in compliant contact when the body
        has soft contact (an event of `kind`), else the run stops; the log says which and why."""
        before = c.character if c is not None else Character.NONE
        if self.soft is None:
            status = SimulatorStatus(NO_CONSISTENT_CONTACT, self.t,
                                     message + "; give the simulator a soft contact model to go on")
            self.state.stopped = status
            self.events.append(EventRecord(self.t, "stop", self.model.soles[i].name, before, before,
                                           {"reason": status.message}))
            return
        self.contacts[i] = None
        self.compliant = self.compliant | {i}
        self.state.handed_off = tuple(pair for pair in self.state.handed_off if pair[0] != i) + ((i, self.t),)
        self.events.append(EventRecord(self.t, kind, self.model.soles[i].name, before, Character.NONE,
                                       {"reason": message, "resolution": "the sole goes on in compliant contact "
                                        "(spheres at its corners, soft_contact.py)"}))

    # -- impacts ---------------------------------------------------------------------------
    def _impact(self) -> None:
        """Plastic impact (19)+(21) with every sole that touches now, re-solved until consistent."""
        st = self.state
        ev = self.evaluator.reference(st.t, st.q, st.v)
        out = plastic_impact(self.model, self.settings, self.modes, ev, st.contacts, st.compliant, st.obj.support,
                             self.force_tolerance())
        if out is None:
            # The gap function jumped: a corner already below the surface entered the support
            # region from the side. Side contact with the support is not modelled; go on.
            st.events.append(EventRecord(st.t, "side-entry", "", Character.NONE, Character.NONE))
            return
        st.v = out.v
        st.contacts = out.contacts
        if out.restitution > 0:
            for i in out.impacting:
                st.contacts[i] = None
        st.bounced = frozenset(out.impacting) if out.restitution > 0 else frozenset()
        st.impacts.append(out.record)
        for i in out.impacting:
            self._log("impact", i, out.before[i], impulse=out.record.impulse.copy(), warnings=list(out.warnings))


