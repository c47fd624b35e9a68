"""The hybrid simulation: free flight, impacts, contact motion and changes of contact character.

Between events the state y = [q, v] is integrated with scipy's DOP853 (rtol 1e-10 by default).
Every change is an event function of (t, y) located by root finding (brentq, as solve_ivp does)
on the integrator's dense output (to 1e-9 s or better; the tests measure about 1e-12 s), never
by shrinking a fixed step:

    touch-down / slap-back   gap of a free corner above the support reaches zero -> impact
    to-edge                  the CoP of a FULL contact reaches an edge of the sole
    to-corner                the CoP of an EDGE contact reaches the end of the edge
    lift-off                 the normal reaction of a sole reaches zero

After each event the contact set is made consistent (`_settle`): a contact whose normal force
(or, at an impact, impulse) would pull is released, a CoP outside the sole turns the contact
into an edge or corner contact, and an impact is re-solved with the new set.

One integration path: the integrator restarts (with `_settle`) only at an event or when an
input changes. `advance` may be called any number of times: the running integration goes on
across the points where it is called (outputs there come from the dense output), so a run
advanced in 1 ms pieces (the FMU) takes exactly the integrator steps of one call to its end
(the library), and a run with held inputs does not depend on where its outputs are taken.

The seams, after Drake's Simulator / IntegratorBase: the automaton here (`Simulator`: advance,
settling, impacts, mode changes; its mutable state one `SimulationState`) asks an `Evaluator`
(evaluator.py: the kernel or the Python reference) for the dynamics, and drives an event
integrator (event_integrator.py, chosen by `Settings.integrator`) that knows the model only
through the right-hand side, the event functions and the kernel's optional native step. Contact
modes beyond the paper's contact (friction, soft contact, new ones) come in through
contact_modes.py's interface.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from .automaton import (
    NO_CONSISTENT_CONTACT,
    REACHED_END,
    STOP_CONDITION,
    ContactAutomaton,
    EventRecord,
    SimulationState,
    SimulatorStatus,
    StateField,
)
from .contact import SoleContact
from .contact_modes import ContactMode, CopAtBoundary, EventTag, LiftOff, ModeEvent, StopCondition, Touch
from .contact_solve import ImpactRecord, consistent_corners
from .dynamics import Evaluation
from .evaluator import Evaluator, configuration_rate
from .event_integrator import EventProblem, make_integrator, restore_integrator
from .friction import Friction, StickSlip
from .integrators.stiffness import Stiffness
from .model import FlierModel
from .objects import ContactObject, SupportRegion, rpy_to_matrix
from .soft_contact import SoftContact

__all__ = ["NO_CONSISTENT_CONTACT", "REACHED_END", "STOP_CONDITION", "EventRecord", "ImpactRecord", "JointReference",
           "Settings", "SimulationState", "Simulator", "SimulatorStatus", "configuration_rate", "consistent_corners",
           "place_on_object", "support_under_sole"]


@dataclass(frozen=True)
class Settings:
    """Numerical settings of the hybrid simulation [choice, see README]."""

    rtol: float = 1e-10
    atol: float = 1e-11
    max_step: float = np.inf
    baumgarte_omega: float = 20.0   # rad/s
    baumgarte_zeta: float = 1.0
    gap_hysteresis: float = 1e-12   # m: a corner touches at gap = -hysteresis, so a corner that
    #                                 has just been released at gap 0 does not re-touch at once
    touch_tolerance: float = 1e-9   # m: corners this close at an impact touch together
    settle_speed: float = 1e-4      # m/s: an impact slower than this ends rocking (flat contact)
    restitution: float = 0.0        # normal restitution of impacts (0: the paper's plastic impact)
    max_events: int = 10000         # in one advance call: more is taken for a chattering contact (RuntimeError)
    kernel: str = "auto"            # "auto": the compiled kernel where it applies (flier_model/kernel),
    #                                 else the Python reference; "python": always the reference
    stepper: str = "auto"           # "auto": the kernel takes the integrator's steps where it applies
    #                                 (kernel/stepper.py); "python": scipy's DOP853 steps them
    integrator: str = "dop853"      # the event integrator (event_integrator.INTEGRATORS): "dop853"; "rosenbrock"
    #                                 (ROS34PW2); "auto": the cheaper by the steps measured (docs/integrators.md)
    continue_smooth_inputs: bool = True  # new inputs whose object pose and twist continue the running
    #                                 ones (CONTINUITY) go on in the running integration, no restart


@dataclass
class JointReference:
    """Joint references of the PD control (22) as functions of time.

    Each of q_ref (rad), dq_ref (rad/s), tau_ff (N m) is an array of n, or a callable t -> array.
    With `origin` (s) and an array q_ref, the reference angle moves at its rate from there,
    q_ref + dq_ref (t - origin): a first-order hold, as a co-simulation step holds its sampled
    inputs (cosim.py); None: q_ref as given.
    """

    q_ref: np.ndarray | Callable[[float], np.ndarray]
    dq_ref: np.ndarray | Callable[[float], np.ndarray]
    tau_ff: np.ndarray | Callable[[float], np.ndarray]
    origin: float | None = None

    @classmethod
    def hold(cls, q_ref: np.ndarray) -> "JointReference":
        n = len(q_ref)
        return cls(np.asarray(q_ref, dtype=float), np.zeros(n), np.zeros(n))

    def at(self, t: float):
        q_ref, dq_ref, tau_ff = (x(t) if callable(x) else x for x in (self.q_ref, self.dq_ref, self.tau_ff))
        if self.origin is not None and not callable(self.q_ref):
            q_ref = q_ref + dq_ref * (t - self.origin)
        return q_ref, dq_ref, tau_ff


@dataclass
class _Run:
    """The running integration: its integrator, the tags of its events, the caller's stop function."""

    integrator: object
    tags: list
    stop: Callable | None


class Simulator:
    """Hybrid simulation of one flier touching one object: the contact automaton.

    Args:
        model: the flier.
        obj: the object (motion and support region).
        q, v: initial state (Pinocchio coordinates, see model.py).
        t: initial time (s).
        contacts: initial contact per sole (None: detect the soles touching at t).
        reference: joint references (default: hold the model's reference posture).
        k, b: PD gains (default: the model's).
        settings: numerical settings.
        soft: soft contact of the other body parts (soft_contact.py); None: soles only.
        friction: Coulomb friction of the sole contacts (friction.py); None: no slip.
        compliant_soles: indices of the soles whose contact is compliant (soft_contact.py)
            instead of the paper's rigid contact.
        modes: further contact modes (contact_modes.ContactMode), after friction's.
    """

    t, q, v, obj, contacts, compliant, events, impacts = (StateField() for _ in range(8))

    def __init__(self, model: FlierModel, obj: ContactObject, q: np.ndarray, v: np.ndarray, *,
                 t: float = 0.0, contacts: Sequence[SoleContact | None] | None = None,
                 reference: JointReference | None = None, k=None, b=None,
                 settings: Settings = Settings(), soft: SoftContact | None = None,
                 friction: Friction | None = None, compliant_soles=frozenset(), modes: Sequence[ContactMode] = ()):
        self.model = model
        self.settings = settings
        self.soft = soft
        self.friction = friction
        # Contact modes beyond the paper's no-slip contact, each its own module; the automaton
        # asks them generically for their events, their handling and their consistency.
        self.modes = ([StickSlip(model, friction)] if friction is not None else []) + list(modes)
        if compliant_soles and soft is None:
            raise ValueError("compliant soles need the soft contact model (soft=SoftContact.of_model(model))")
        self.state = SimulationState(float(t), np.array(q, dtype=float), np.array(v, dtype=float), obj,
                                     reference or JointReference.hold(model.q_reference),
                                     compliant=frozenset(compliant_soles))
        self.evaluator = Evaluator(model, settings, self.state, soft=soft, modes=self.modes,
                                   k=model.k if k is None else np.asarray(k, dtype=float),
                                   b=model.b if b is None else np.asarray(b, dtype=float))
        self.stiffness = Stiffness(self.evaluator)  # the W of the implicit integrators (integrators/stiffness.py)
        self.automaton = ContactAutomaton(model, settings, self.state, self.evaluator, self.modes, soft=soft,
                                          friction=friction)
        self._run: _Run | None = None
        self.contacts = list(self.automaton.touching_contacts() if contacts is None else contacts)

    @property
    def stopped(self) -> SimulatorStatus | None:
        """The status the simulation stopped with (it then advances no further), or None."""
        return self.state.stopped

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything the simulation itself evolves, as plain copies (picklable when the inputs
        are): restoring it with set_state continues bit for bit. That includes the running
        integration (the integrator's step state, armed events) and the inputs it runs with (the
        object, the joint reference); the gains are the owner's parameters (see cosim.py)."""
        st, run = self.state, self._run
        return {"t": st.t, "q": st.q.copy(), "v": st.v.copy(), "contacts": list(st.contacts),
                "events": list(st.events), "impacts": list(st.impacts), "stopped": st.stopped,
                "compliant": st.compliant, "bounced": st.bounced, "obj": st.obj, "reference": st.reference,
                "horizon": st.horizon, "first_step": st.first_step,
                "segment": {"integrator": run.integrator.state(), "tags": list(run.tags)} if run else None,
                "integrator_memory": dict(self.stiffness.memory),  # Settings.integrator "auto"
                "settled": (st.settled[0], frozenset(st.settled[1])), "handed_off": st.handed_off}

    def set_state(self, state: dict) -> None:
        st = self.state
        st.t = float(state["t"])
        st.q = np.array(state["q"], dtype=float)
        st.v = np.array(state["v"], dtype=float)
        st.contacts = list(state["contacts"])
        st.events = list(state["events"])
        st.impacts = list(state["impacts"])
        st.stopped = state["stopped"]
        st.compliant = frozenset(state.get("compliant", st.compliant))
        st.bounced = frozenset(state.get("bounced", ()))
        st.settled = state.get("settled", (None, frozenset()))
        st.handed_off = tuple(state.get("handed_off", ()))
        self.evaluator.clear()
        self._run = None
        if "obj" in state:
            st.obj, st.reference, st.horizon = state["obj"], state["reference"], state["horizon"]
            st.first_step = state.get("first_step")
            self.stiffness.memory = dict(state.get("integrator_memory", {}))
        saved = state.get("segment")
        if saved is not None:
            keep = [j for j, tag in enumerate(saved["tags"]) if not isinstance(tag, StopCondition)]
            tags = [saved["tags"][j] for j in keep]
            s = self.settings
            integrator = restore_integrator(s.integrator, self._problem([self._event_function(g) for g in tags]),
                                            saved["integrator"], keep, rtol=s.rtol, atol=s.atol, max_step=s.max_step)
            self._run = _Run(integrator, tags, None)  # its stop function, never saved, is dropped

    def set_object(self, obj: ContactObject) -> None:
        """Replace the object's motion (e.g. a new second-order hold of a platform's inputs);
        contacts keep their anchors in object coordinates. The integration restarts here."""
        self.state.obj = obj
        self.evaluator.clear()
        self._run = None

    @property
    def reference(self) -> JointReference:
        return self.state.reference

    @reference.setter
    def reference(self, reference: JointReference) -> None:
        """New joint references; the integration restarts here."""
        self.state.reference = reference
        self.evaluator.clear()
        self._run = None

    INPUT_TOLERANCE = 1e-12  # relative: inputs this close to the running ones count as held
    # [choice] the new object's pose (m, rad) and twist (m/s, rad/s) this close to the running one's
    # at the communication point continue the integration (after the projection onto the
    # contacts: unprojected, the mismatches add up over the 1 / (omega h) windows the contacts'
    # stabilisation takes to remove them, 1.4e-6 m at 1 ms on tests/test_moving_platform.py's
    # heave). A third-order platform hold at 10 ms on ShipDeck's sea state 5 is off by about 1e-10
    # to 5e-10 m and 2e-8 to 3e-7 m/s (with the waves' snap); a second-order hold at 10 ms by 1.4e-7 m
    # and 4e-5 m/s, which restarts (at 1 ms by j h^3 / 6 and j h^2 / 2, which often continues).
    CONTINUITY = {"p": 1e-8, "R": 1e-8, "v": 1e-6, "w": 1e-6}

    def set_inputs(self, obj: ContactObject, reference: JointReference, until: float) -> bool:
        """Inputs from now (self.t) on, e.g. a co-simulation step's second-order hold of the
        platform's signals and its joint references, valid until `until` (s).

        When they are the inputs the running integration already uses (the same support and
        references; the object's pose, twist and acceleration equal at now and at `until` to
        1e-12 relative), nothing changes and the integration goes on across this point: a still
        object, or one whose hold continues the one running, such as a motion polynomial of
        degree <= 2 about a fixed axis. When the object's new pose and twist continue the running
        motion's (`_continues`: a third-order platform hold) the running integration goes on with
        the new inputs, its steps ending at `until`, unless an event function is not clearly
        positive under them. Otherwise the integration restarts here, its first segment bounded
        by `until` (the next inputs will likely differ again). Returns whether the inputs were held."""
        st = self.state
        held = _same_reference(reference, st.reference) and (
            obj is st.obj or ((obj.support, obj.walls) == (st.obj.support, st.obj.walls)
                              and all(_same_kinematics(obj.motion.at(t), st.obj.motion.at(t), self.INPUT_TOLERANCE)
                                      for t in (st.t, until))))
        if held:
            return True
        running = self._run
        if running is not None and self._continues(obj, running):
            # the running integration goes on from the state projected onto the contacts under the
            # new inputs (the hold's mismatch, small, would otherwise add up window after window):
            # no settling, no new integrator; where an event function is not clearly positive
            # there the restart below decides
            st.obj, st.reference = obj, reference
            self.evaluator.clear()
            self.automaton.project()
            if running.integrator.continue_with_new_inputs(float(until), np.concatenate([st.q, st.v])):
                return False
        # The state is continuous across the point (only the inputs' acceleration jumps), so the
        # new integration starts with the step size the interrupted one had reached on its own
        # (not the one its bound cut short): scipy's first-step heuristic ignores stiffness and
        # on the ship deck tried the whole 10 ms window, rejected three times per window.
        self.set_object(obj)
        st.reference = reference
        st.horizon = float(until)
        st.first_step = running.integrator.free_step if running is not None else None
        return False

    def _continues(self, obj: ContactObject, running: _Run) -> bool:
        """New inputs continue the running integration: the setting on, its last step ended here,
        the same support and walls, no sole handed to compliant contact (a restart may take it
        back), no contact that stops at a settle (ContactMode.stopping), and the object's pose
        and twist here within CONTINUITY of the running motion's."""
        st = self.state
        if not self.settings.continue_smooth_inputs or running.integrator.t != st.t or st.handed_off:
            return False
        if (obj.support, obj.walls) != (st.obj.support, st.obj.walls):
            return False
        if self.modes and any(c is not None and c.slip is not None for c in st.contacts):
            # a contact a settle would change now (a creeping slip that may stick; only a slip stops)
            ev = self.current()
            if any(mode.stopping(c, i, ev) is not None for mode in self.modes
                   for i, c in enumerate(st.contacts) if c is not None):
                return False
        a, b = obj.motion.at(st.t), st.obj.motion.at(st.t)
        c = self.CONTINUITY
        return bool(np.max(np.abs(a.p - b.p)) <= c["p"] and np.max(np.abs(a.R - b.R)) <= c["R"]
                    and np.max(np.abs(a.v - b.v)) <= c["v"] and np.max(np.abs(a.w - b.w)) <= c["w"])

    # -- evaluation ------------------------------------------------------------------------
    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray, contacts=None) -> Evaluation:
        """The Python reference's evaluation (with `contacts`, default the current set)."""
        return self.evaluator.reference(t, q, v, contacts)

    def current(self) -> Evaluation:
        """The evaluation at the current state, for the contact logic (Evaluator.evaluate)."""
        return self.evaluator.evaluate(self.t, self.q, self.v)

    def reached(self) -> Evaluation:
        """The evaluation at the state reached, for outputs (Evaluator.for_output)."""
        return self.evaluator.for_output(self.t, self.q, self.v)

    # -- events ----------------------------------------------------------------------------
    def _event_tags(self) -> list[EventTag]:
        """The events armed now (each an event function that falls through zero at its event)."""
        st = self.state
        tags: list[EventTag] = []
        ev = self.current()
        ev0 = None  # the touch offsets' evaluation, only after a bounce: see below
        arm = self.automaton.force_tolerance() * 1e-3
        for i, c in enumerate(st.contacts):
            touching = c.corners if c is not None else frozenset()
            if i in st.bounced and ev0 is None:
                # the evaluation the integration's functions start from (with the compiled kernel
                # that is not `current()` to the bit, and an offset is meant to start at 0)
                ev0 = self.evaluator.at_state(st.t, np.concatenate([st.q, st.v]))
                ev0 = ev0 if ev0.source == "kernel" else ev  # the reference's: current(), as it always was
            if i not in st.compliant:
                tags += [Touch(i, k, self._touch_offset(ev0.gaps[i][k]) if i in st.bounced else 0.0)
                         for k in range(4) if k not in touching]
            if c is None:
                continue
            # A force or CoP event is armed only while its function is clearly positive: a
            # contact held at zero (see _change) must not fire again at once.
            if ev.reactions[i].normal > arm:
                tags.append(LiftOff(i))
            tags += [CopAtBoundary(i, k) for k, margin in enumerate(ev.reactions[i].margins) if margin > arm]
        for mode in self.modes:
            tags += mode.event_tags(st.contacts, ev, arm)
        return tags

    def _event_function(self, tag: EventTag):
        at = self.evaluator.at_state
        if isinstance(tag, ModeEvent):
            mode = self.automaton.mode_of(tag)
            return lambda t, y: mode.value(tag, at(t, y))
        if isinstance(tag, Touch):
            i, k, hyst = tag.sole, tag.corner, self.settings.gap_hysteresis + tag.offset
            if self.state.obj.support == SupportRegion.plane():  # (it changes only with a restart)
                def gap_on_plane(t, y):
                    g = at(t, y).gaps[i][k]
                    return g + hyst if g == g else 1.0  # a NaN corner: in no region, as below
                return gap_on_plane

            def gap(t, y):
                ev = at(t, y)
                if not self.state.obj.support.contains(ev.obj.to_object(ev.feet[i].p_corners[k])):
                    return 1.0
                return ev.gaps[i][k] + hyst
            return gap
        i = tag.sole
        if isinstance(tag, LiftOff):
            return lambda t, y: at(t, y).reactions[i].normal
        return lambda t, y: at(t, y).reactions[i].margins[tag.boundary]

    def _touch_offset(self, gap: float) -> float:
        """A corner that a bounce released where it touched (gap = -hysteresis; `bounced`) may
        sit a round-off below that; its touch function then starts at zero instead of just below
        it, or the next touch-down would not be seen (a function must start >= 0 to fall through).
        It starts a hair above zero (1e-18 m), not at zero: brentq returns a root at the step's
        start where the function is exactly 0 there, i.e. an impact at once of a corner that first
        lifts and only comes down later in the step (the rocking block's pivot after its slap)."""
        start = gap + self.settings.gap_hysteresis
        return 1e-18 - float(start) if -self.settings.gap_hysteresis < start < 0 else 0.0

    def _problem(self, events) -> EventProblem:
        ev = self.evaluator
        return EventProblem(ev.rate, events, ev.native_step if self.settings.kernel != "python" else None,
                            self.stiffness)

    # -- main loop -------------------------------------------------------------------------
    def advance(self, t_end: float, *, sample_times: Sequence[float] = (), on_sample=None,
                stop: Callable[[Evaluation], float] | None = None) -> SimulatorStatus:
        """Integrate from self.t to t_end across every event.

        The integration runs on across t_end: a later call continues it (the state at t_end is
        the dense output's), so advancing to t_end in pieces takes the same steps as one call.

        Args:
            t_end: final time (s).
            sample_times: times (s, increasing, in (t, t_end]) at which `on_sample(ev)` is called.
            on_sample: callback receiving the Evaluation at each sample time.
            stop: optional event function of the Evaluation; the run stops where it falls to zero.
                A different stop function than the running integration's restarts it.

        Returns:
            Why it returned: t_end reached, or stopped (then `stopped` holds the same status).
        """
        st = self.state
        samples = [ts for ts in sample_times if st.t < ts <= t_end]

        def emit(upto: float, integ) -> None:
            while samples and samples[0] <= upto:
                ts = samples.pop(0)
                if on_sample is not None:
                    q, v = self.evaluator.split(integ.dense(ts))
                    on_sample(self.evaluator.for_output(ts, q, v))

        logged, t_start = len(st.events), st.t  # the bound is on one call's events: a long run's log grows
        while st.t < t_end and st.stopped is None:
            if len(st.events) - logged > self.settings.max_events:
                raise RuntimeError(f"more than {self.settings.max_events} events between t = {t_start} s and "
                                   f"{t_end} s (chattering contact?)")
            run = self._run
            if run is not None and run.stop is not stop:
                run = None
            if run is None:
                run = self._run = self._restart(stop)
                if st.stopped is not None:  # settling found no way on (Painleve, no soft contact)
                    self._run = None
                    break
            integ = run.integrator
            if integ.dense is None or integ.t <= st.t:  # the last step ends here: take the next
                integ.step()
                continue
            if integ.hit is not None and integ.hit[0] <= t_end:
                t_ev, j = integ.hit
                emit(t_ev, integ)
                st.t = float(t_ev)
                st.q, st.v = self.evaluator.split(integ.dense(t_ev))
                self._run = None
                self.automaton.handle(run.tags[j])
                self.automaton.stop_if_stuck()
                self.evaluator.clear()
            elif integ.t >= t_end:
                emit(t_end, integ)
                st.q, st.v = self.evaluator.split(integ.dense(t_end) if integ.t > t_end else integ.y)
                st.t = float(t_end)
            else:
                emit(integ.t, integ)
                st.q, st.v = self.evaluator.split(integ.y)
                st.t = float(integ.t)
                if integ.crawling and self.automaton.stop_crawling(integ):
                    self._run = None
        return st.stopped or SimulatorStatus(REACHED_END, st.t, "end time reached")

    def _restart(self, stop) -> _Run:
        """A new integration from the current state: settle the contact set, arm the events."""
        st, s = self.state, self.settings
        self.evaluator.clear()
        self.automaton.settle()
        tags = self._event_tags()
        funcs = [self._event_function(tag) for tag in tags]
        if stop is not None:
            funcs.append(lambda t, y: stop(self.evaluator.at_state(t, y)))
            tags.append(StopCondition())
        horizon, st.horizon = st.horizon, np.inf
        first_step, st.first_step = st.first_step, None
        integrator = make_integrator(s.integrator, self._problem(funcs), st.t, np.concatenate([st.q, st.v]),
                                     horizon if horizon > st.t else np.inf, rtol=s.rtol, atol=s.atol,
                                     max_step=s.max_step, first_step=first_step)
        return _Run(integrator, tags, stop)

def _same_kinematics(a, b, tol: float) -> bool:
    if a is b:
        return True
    return all(np.all(np.abs(x - y) <= tol * (1.0 + np.abs(y))) for x, y in  # np.allclose's test, cheaper
               ((a.p, b.p), (a.R, b.R), (a.v, b.v), (a.w, b.w), (a.a, b.a), (a.alpha, b.alpha)))


def _same_reference(a: JointReference, b: JointReference) -> bool:
    """Whether two references are the same function of time (a first-order hold whose line is
    the running one's, or whose rate is zero, whatever its origin)."""
    pairs = list(zip((a.q_ref, a.dq_ref, a.tau_ff), (b.q_ref, b.dq_ref, b.tau_ff)))
    if any(callable(x) or callable(y) for x, y in pairs):
        return all(x is y if callable(x) or callable(y) else np.array_equal(x, y) for x, y in pairs)
    if not (np.array_equal(a.dq_ref, b.dq_ref) and np.array_equal(a.tau_ff, b.tau_ff)):
        return False
    if (a.origin is None and b.origin is None) or not np.any(a.dq_ref):
        return np.array_equal(a.q_ref, b.q_ref)
    if a.origin is None or b.origin is None:
        return False
    return np.array_equal(a.q_ref, b.q_ref + b.dq_ref * (a.origin - b.origin))



def support_under_sole(model: FlierModel, q: np.ndarray, obj: ContactObject, sole: str, *, margin: float = 0.001,
                       t: float = 0.0) -> SupportRegion:
    """A support under one sole only (the paper's Sec. 7): the half of the object's surface on
    that sole's side of a line `margin` (m) beyond its inner edge (the side edge facing the other
    soles), so the other soles have nothing under them. Follows the sole's heading."""
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    kin = obj.motion.at(t)
    i = model.sole_index[sole]
    centre = kin.to_object(data.oMf[model.sole_frame_ids[i]].translation)
    others = [kin.to_object(data.oMf[f].translation) for k, f in enumerate(model.sole_frame_ids) if k != i]
    y_sole = (kin.R.T @ data.oMf[model.sole_frame_ids[i]].rotation[:, 1])[:2]
    toward = (np.mean(others, axis=0) - centre)[:2] if others else y_sole
    n = y_sole * (1.0 if toward @ y_sole >= 0 else -1.0)
    n /= np.linalg.norm(n)
    corners = np.array([kin.to_object(data.oMf[f].translation)[:2] for f in model.corner_frame_ids[i]])
    return SupportRegion(half_plane=(float(n[0]), float(n[1]), float(np.max(corners @ n) + margin)))


def place_on_object(model: FlierModel, obj: ContactObject, *, joints=None, dq=None, x: float = 0.0, y: float = 0.0,
                    yaw: float = 0.0, height: float = 0.0, level_sole: str | None = None,
                    orientation: Sequence[float] | None = None, t: float = 0.0):
    """Initial (q, v) of a flier placed relative to the object frame at time t.

    The sole `level_sole` (default: the first) is parallel to the object's surface with heading
    `yaw` (rad, about z_O), unless `orientation` gives the basic body's roll, pitch, yaw in O
    (rad, Z-Y-X); the basic body's origin is at (x, y) in O; the lowest sole corner is
    `height` (m) above the surface. The flier moves with the object (its velocity is the
    object's velocity field) plus the joint rates `dq`.
    """
    pm = model.pin_model
    joints = model.q_reference if joints is None else np.asarray(joints, dtype=float)
    dq = np.zeros(model.n) if dq is None else np.asarray(dq, dtype=float)
    for name, arr in (("joints", joints), ("dq", dq)):
        if arr.shape != (model.n,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be {model.n} finite values")
    if not (np.isfinite(height) and height >= 0):
        raise ValueError(f"height must be finite and >= 0 m, got {height}")
    q = model.neutral_q(joints)
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    i_level = model.sole_index[level_sole] if level_sole else 0
    R_BS = data.oMf[model.sole_frame_ids[i_level]].rotation
    R_OB = rpy_to_matrix(0.0, 0.0, yaw) @ R_BS.T if orientation is None else rpy_to_matrix(*orientation)
    corners_B = np.array([data.oMf[f].translation for ids in model.corner_frame_ids for f in ids])
    z_lowest = (corners_B @ R_OB.T)[:, 2].min()
    p_OB = np.array([x, y, height - z_lowest])
    kin = obj.motion.at(t)
    R_WB = kin.R @ R_OB
    p_WB = kin.to_world(p_OB)
    q[:3] = p_WB
    q[3:7] = pin.Quaternion(R_WB).coeffs()
    v = np.zeros(model.nv)
    v[:3] = R_WB.T @ kin.point_velocity(p_WB)
    v[3:6] = R_WB.T @ kin.w
    v[6:] = dq
    return q, v
