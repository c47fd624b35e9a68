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
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from .contact import Character, SoleContact, constraint_rows, corner_normal_accelerations, corner_normal_velocities, new_contact
from .dynamics import (
    Evaluation,
    evaluate,
    kinematics,
    mass_matrix_and_bias,
    pd_torque,
    sole_reaction,
    solve_impact,
    wrench_from_rows,
)
from .friction import Friction, StickSlip, rows_in_mode
from .kernel import kernel_evaluate
from .kernel.stepper import make_solver
from .model import CORNER_NAMES, EDGE_NAMES, FlierModel
from .objects import ContactObject, SupportRegion, rpy_to_matrix
from .soft_contact import SoftContact
from .spatial import GRAVITY, cross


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
    max_events: int = 10000
    kernel: str = "auto"            # "auto": the compiled kernel where it applies (flier_model/kernel),
    #                                 else the Python reference; "python": always the reference
    stepper: str = "auto"           # "auto": the kernel takes the integrator's steps where it applies
    #                                 (kernel/stepper.py); "python": scipy's DOP853 steps them


@dataclass
class JointReference:
    """Joint references of the PD control (22) as functions of time.

    Each of q_ref (rad), dq_ref (rad/s), tau_ff (N m) is an array of n, or a callable t -> array.
    """

    q_ref: np.ndarray | Callable[[float], np.ndarray]
    dq_ref: np.ndarray | Callable[[float], np.ndarray]
    tau_ff: np.ndarray | Callable[[float], np.ndarray]

    @classmethod
    def hold(cls, q_ref: np.ndarray) -> "JointReference":
        n = len(q_ref)
        return cls(np.asarray(q_ref, dtype=float), np.zeros(n), np.zeros(n))

    def at(self, t: float):
        return tuple(x(t) if callable(x) else x for x in (self.q_ref, self.dq_ref, self.tau_ff))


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


class Simulator:
    """Hybrid simulation of one flier touching one object.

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
    """

    def __init__(self, model: FlierModel, obj: ContactObject, q: np.ndarray, v: np.ndarray, *,
                 t: float = 0.0, contacts: Sequence[SoleContact | None] | None = None,
                 reference: JointReference | None = None, k=None, b=None,
                 settings: Settings = Settings(), soft: SoftContact | None = None,
                 friction: Friction | None = None, compliant_soles=frozenset()):
        self.model = model
        self.obj = obj
        self.settings = settings
        self.soft = soft
        self.friction = friction
        # Contact modes beyond the paper's no-slip contact, each its own module; the loop below
        # asks them generically for their events, their handling and their consistency.
        self.modes = [StickSlip(model, friction)] if friction is not None else []
        self._mode_of = {kind: mode for mode in self.modes for kind in mode.KINDS}
        self.compliant = frozenset(compliant_soles)
        self._bounced: frozenset[int] = frozenset()  # soles a bounce released at the last impact
        if self.compliant and soft is None:
            raise ValueError("compliant soles need the soft contact model (soft=SoftContact.of_model(model))")
        self.data = model.pin_model.createData()
        self._segment: _Segment | None = None
        self._horizon = np.inf
        self._first_step: float | None = None  # s: where a restart for new inputs starts (set_inputs)
        self._reference = reference or JointReference.hold(model.q_reference)
        self.k = model.k if k is None else np.asarray(k, dtype=float)
        self.b = model.b if b is None else np.asarray(b, dtype=float)
        self.t = float(t)
        self.q = np.array(q, dtype=float)
        self.v = np.array(v, dtype=float)
        self.events: list[EventRecord] = []
        self.impacts: list[ImpactRecord] = []
        self._cache: dict = {}
        if contacts is None:
            contacts = self._touching_contacts()
        self.contacts: list[SoleContact | None] = list(contacts)
        self.stop_reason: str | None = None

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything the simulation itself evolves, as plain copies (picklable when the inputs
        are): restoring it with set_state continues bit for bit. That includes the running
        integration (the integrator's step state, armed events) and the inputs it runs with (the
        object, the joint reference); the gains are the owner's parameters (see cosim.py)."""
        return {"t": self.t, "q": self.q.copy(), "v": self.v.copy(), "contacts": list(self.contacts),
                "events": list(self.events), "impacts": list(self.impacts), "stop_reason": self.stop_reason,
                "compliant": self.compliant, "bounced": self._bounced,
                "segment": self._segment.state() if self._segment is not None else None,
                "obj": self.obj, "reference": self._reference, "horizon": self._horizon, "first_step": self._first_step}

    def set_state(self, state: dict) -> None:
        self.t = float(state["t"])
        self.q = np.array(state["q"], dtype=float)
        self.v = np.array(state["v"], dtype=float)
        self.contacts = list(state["contacts"])
        self.events = list(state["events"])
        self.impacts = list(state["impacts"])
        self.stop_reason = state["stop_reason"]
        self.compliant = frozenset(state.get("compliant", self.compliant))
        self._bounced = frozenset(state.get("bounced", ()))
        self._cache.clear()
        self._segment = None
        if "obj" in state:
            self.obj, self._reference, self._horizon = state["obj"], state["reference"], state["horizon"]
            self._first_step = state.get("first_step")
        if state.get("segment") is not None:
            self._segment = _Segment.restore(self, state["segment"])

    def set_object(self, obj: ContactObject) -> None:
        """Replace the object's motion (e.g. a new second-order hold of a platform's inputs);
        contacts keep their anchors in object coordinates. The integration restarts here."""
        self.obj = obj
        self._cache.clear()
        self._segment = None

    @property
    def reference(self) -> JointReference:
        return self._reference

    @reference.setter
    def reference(self, reference: JointReference) -> None:
        """New joint references; the integration restarts here."""
        self._reference = reference
        self._cache.clear()
        self._segment = None

    INPUT_TOLERANCE = 1e-12  # relative: inputs this close to the running ones count as held

    def set_inputs(self, obj: ContactObject, reference: JointReference, until: float) -> bool:
        """Inputs from now (self.t) on, e.g. a co-simulation step's second-order hold of the
        platform's signals and its joint references, valid until `until` (s).

        When they are the inputs the running integration already uses (the same support and
        references; the object's pose, twist and acceleration equal at now and at `until` to
        1e-12 relative), nothing changes and the integration goes on across this point: a still
        object, or one whose hold continues the one running, such as a motion polynomial of
        degree <= 2 about a fixed axis. Otherwise the integration restarts here, its first
        segment bounded by `until` (the next inputs will likely differ again). Returns whether
        the inputs were held."""
        held = _same_reference(reference, self._reference) and (
            obj is self.obj or ((obj.support, obj.walls) == (self.obj.support, self.obj.walls)
                                and all(_same_kinematics(obj.motion.at(t), self.obj.motion.at(t), self.INPUT_TOLERANCE)
                                        for t in (self.t, until))))
        if held:
            return True
        # The state is continuous across the point (only the inputs' acceleration jumps), so the
        # new integration starts with the step size the interrupted one had reached on its own
        # (not the one its bound cut short): scipy's first-step heuristic ignores stiffness and
        # on the ship deck tried the whole 10 ms window, rejected three times per window (a
        # quarter of B2's evaluations).
        running = self._segment
        self.set_object(obj)
        self._reference = reference
        self._horizon = float(until)
        self._first_step = running.free_step if running is not None else None
        return False

    # -- evaluation ------------------------------------------------------------------------
    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        q_ref, dq_ref, tau_ff = self.reference.at(t)
        return pd_torque(self.model, q, v, q_ref, dq_ref, tau_ff, self.k, self.b)

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray, contacts=None) -> Evaluation:
        contacts = self.contacts if contacts is None else contacts
        s = self.settings
        return evaluate(self.model, self.data, t, q, v, self.obj.motion.at(t), self.torque(t, q, v), contacts,
                        omega=s.baumgarte_omega, zeta=s.baumgarte_zeta, soft=self.soft,
                        friction=self.friction, compliant_soles=self.compliant, walls=self.obj.walls,
                        support=self.obj.support)

    def current(self) -> Evaluation:
        """The evaluation at the current state, for the contact logic (settling, events): the
        kernel's where it applies (it is the reference's to 1e-12, tests/test_kernel.py), else
        the reference's."""
        ev = kernel_evaluate(self, self.t, self.q, self.v)
        return ev if ev is not None else self.evaluate(self.t, self.q, self.v)

    def reached(self) -> Evaluation:
        """The evaluation at the state reached, for outputs: see `_output_evaluation`."""
        return self._output_evaluation(self.t, self.q, self.v)

    def _output_evaluation(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        """The evaluation for outputs and samples: the kernel's where it applies (as the
        integrator's own), else the reference's. A compliant sole's outputs need its spheres'
        slip velocities, which only the reference returns."""
        ev = kernel_evaluate(self, t, q, v) if not self.compliant else None
        return ev if ev is not None else self.evaluate(t, q, v)

    def _evaluate_y(self, t: float, y: np.ndarray) -> Evaluation:
        key = (t, y.tobytes())
        ev = self._cache.get(key)
        if ev is None:
            q, v = self._split(y)
            ev = kernel_evaluate(self, t, q, v)  # None: the kernel does not apply; the reference does
            if ev is None:
                ev = self.evaluate(t, q, v)
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = ev
        return ev

    def _split(self, y: np.ndarray):
        nq = self.model.nq
        q = y[:nq].copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        return q, y[nq:]

    def _rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                ev = self._evaluate_y(t, y)
        except ValueError:  # non-finite forces at a trial stage thrown deep into a surface:
            return np.full_like(y, np.nan)  # DOP853 rejects the step and retries a shorter one
        dy = ev.__dict__.get("dy")  # the kernel's [configuration_rate(q, v), a], from the same call
        return dy if dy is not None else np.concatenate([configuration_rate(ev.q, ev.v), ev.a])

    # -- events ----------------------------------------------------------------------------
    def _event_functions(self):
        """The event functions armed now (each falls through zero at its event) and their tags."""
        tags = []
        ev = self.current()
        ev0 = None  # the touch offsets' evaluation, only after a bounce: see below
        arm = self._force_tolerance() * 1e-3
        for i, c in enumerate(self.contacts):
            touching = c.corners if c is not None else frozenset()
            if i in self._bounced and ev0 is None:
                # the evaluation the segment's functions start from (with the compiled kernel that
                # is not `current()` to the bit, and an offset is meant to start at 0)
                ev0 = self._evaluate_y(self.t, np.concatenate([self.q, self.v]))
                ev0 = ev0 if "dy" in ev0.__dict__ else ev  # the reference's: current(), as it always was
            if i not in self.compliant:
                tags += [("touch", i, (k, self._touch_offset(ev0.gaps[i][k]) if i in self._bounced else 0.0))
                         for k in range(4) if k not in touching]
            if c is None:
                continue
            # A force or CoP event is armed only while its function is clearly positive: a
            # contact held at zero (see _change) must not fire again at once.
            if ev.reactions[i].normal > arm:
                tags.append(("lift", i, None))
            tags += [("cop", i, k) for k, margin in enumerate(ev.reactions[i].margins) if margin > arm]
        for mode in self.modes:
            tags += mode.tags(self.contacts, ev, arm)
        return [self._event_function(tag) for tag in tags], tags

    def _event_function(self, tag):
        kind, i, k = tag
        if kind in self._mode_of:
            mode = self._mode_of[kind]
            return lambda t, y: mode.value(tag, self._evaluate_y(t, y))
        if kind == "touch":
            corner, offset = k
            return self._make_gap_event(i, corner, self.settings.gap_hysteresis + offset)
        if kind == "lift":
            return lambda t, y: self._evaluate_y(t, y).reactions[i].normal
        return lambda t, y: self._evaluate_y(t, y).reactions[i].margins[k]

    def _touch_offset(self, gap: float) -> float:
        """A corner that a bounce released where it touched (gap = -hysteresis; `_bounced`) may
        sit a round-off below that; its touch function then starts at zero instead of just below
        it, or the next touch-down would not be seen (a function must start >= 0 to fall through).
        It starts a hair above zero (1e-18 m), not at zero: brentq returns a root at the step's
        start where the function is exactly 0 there, i.e. an impact at once of a corner that first
        lifts and only comes down later in the step (the rocking block's pivot after its slap)."""
        start = gap + self.settings.gap_hysteresis
        return 1e-18 - float(start) if -self.settings.gap_hysteresis < start < 0 else 0.0

    def _make_gap_event(self, i: int, k: int, hyst: float):
        def gap(t, y):
            ev = self._evaluate_y(t, y)
            if not self.obj.support.contains(ev.obj.to_object(ev.feet[i].p_corners[k])):
                return 1.0
            return ev.gaps[i][k] + hyst
        return gap

    # -- main loop -------------------------------------------------------------------------
    def advance(self, t_end: float, *, sample_times: Sequence[float] = (), on_sample=None,
                stop: Callable[[Evaluation], float] | None = None) -> None:
        """Integrate from self.t to t_end across every event.

        The integration runs on across t_end: a later call continues it (the state at t_end is
        the dense output's), so advancing to t_end in pieces takes the same steps as one call.

        Args:
            t_end: final time (s).
            sample_times: times (s, increasing, in (t, t_end]) at which `on_sample(ev)` is called.
            on_sample: callback receiving the Evaluation at each sample time.
            stop: optional event function of the Evaluation; the run stops where it falls to zero.
                A different stop function than the running integration's restarts it.
        """
        samples = [ts for ts in sample_times if self.t < ts <= t_end]

        def emit(upto: float, seg: "_Segment") -> None:
            while samples and samples[0] <= upto:
                ts = samples.pop(0)
                if on_sample is not None:
                    q, v = self._split(seg.dense(ts))
                    on_sample(self._output_evaluation(ts, q, v))

        while self.t < t_end and self.stop_reason is None:
            if len(self.events) > self.settings.max_events:
                raise RuntimeError(f"more than {self.settings.max_events} events before t = {t_end} s "
                                   "(chattering contact?)")
            seg = self._segment
            if seg is not None and seg.stop is not stop:
                seg = None
            if seg is None:
                seg = self._segment = self._restart(stop)
                if self.stop_reason is not None:  # settling found no way on (Painleve, no soft contact)
                    self._segment = None
                    break
            if seg.dense is None or seg.t <= self.t:  # the last step ends here: take the next
                seg.step()
                continue
            if seg.hit is not None and seg.hit[0] <= t_end:
                t_ev, j = seg.hit
                emit(t_ev, seg)
                self.t = float(t_ev)
                self.q, self.v = self._split(seg.dense(t_ev))
                self._segment = None
                self._handle(seg.tags[j])
                self._stop_if_stuck()
                self._cache.clear()
            elif seg.t >= t_end:
                emit(t_end, seg)
                self.q, self.v = self._split(seg.dense(t_end) if seg.t > t_end else seg.y)
                self.t = float(t_end)
            else:
                emit(seg.t, seg)
                self.q, self.v = self._split(seg.y)
                self.t = float(seg.t)
                if seg.crawling:
                    self._stop_crawling()

    def _stop_crawling(self) -> None:
        """The integration crawls (CRAWL_STEPS accepted steps within CRAWL_SPAN) while rigid
        contacts slip: a slip whose direction the coupled dynamics do not follow (the stored
        direction against a velocity that nears zero sideways; docs/method.md §9). Those soles go
        on in compliant contact when the body has soft contact [choice, as for a chatter]; a
        crawl without a slipping contact is left to run (stiff soft contact is slow, not wrong)."""
        slipping = [i for i, c in enumerate(self.contacts) if c is not None and c.slip is not None]
        for i in slipping:
            self._resolve_paradox(i, self.contacts[i], f"the integration crawls ({_Segment.CRAWL_STEPS} steps "
                                  f"within {_Segment.CRAWL_SPAN} s) while the sole slips: no slip direction the "
                                  "dynamics follow", kind="compliant")
        if slipping:
            self._segment = None

    def _restart(self, stop) -> "_Segment":
        """A new integration from the current state: settle the contact set, arm the events."""
        self._cache.clear()
        self._settle()
        funcs, tags = self._event_functions()
        if stop is not None:
            funcs.append(lambda t, y: stop(self._evaluate_y(t, y)))
            tags.append(("stop", None, None))
        horizon, self._horizon = self._horizon, np.inf
        first_step, self._first_step = self._first_step, None
        return _Segment(self, funcs, tags, stop, horizon if horizon > self.t else np.inf, first_step=first_step)

    STUCK_EVENTS = 12
    STUCK_TIME = 1e-5  # s: a corner dragged on the surface by a no-slip contact re-touches every 2e-7 s

    def _stop_if_stuck(self) -> None:
        """Contact changes that repeat at one instant or nearly (STUCK_EVENTS within STUCK_TIME),
        release and re-touch alternating: without friction the contact would have to slide (a
        tangential reaction without a normal one), with it no mode of the rigid contact is
        consistent. The sole goes on in compliant contact when the body has soft contact
        [choice, as for Painleve's paradox], else the run stops. The log says which."""
        recent = self.events[-self.STUCK_EVENTS:]
        if not (len(recent) == self.STUCK_EVENTS and recent[-1].t - recent[0].t < self.STUCK_TIME):
            return
        why = ("contact cannot continue without sliding (tangential reaction with zero normal reaction), "
               "which the no-slip contact does not model" if self.friction is None else
               f"no consistent rigid contact: release and re-touch alternate within {self.STUCK_TIME} s")
        i = self.model.sole_index[recent[-1].sole]
        self._resolve_paradox(i, self.contacts[i], why, kind="compliant")

    def _handle(self, tag) -> None:
        kind, i, k = tag
        if kind == "stop":
            self.stop_reason = "stop condition"
            self.events.append(EventRecord(self.t, "stop", "", Character.NONE, Character.NONE))
            return
        if kind == "touch":
            self._impact()
            return
        c = self.contacts[i]
        if kind in self._mode_of:
            self.contacts[i], logged, detail = self._mode_of[kind].on_event(tag, c, self.current())
            if logged:
                self._log(logged, i, c.character, **detail)
            return
        if kind == "lift":
            self._change(i, frozenset(), "lift-off")
        elif c.character == Character.FULL:  # the CoP reached edge k
            self._change(i, frozenset([k, (k + 1) % 4]), "to-edge", edge=EDGE_NAMES[k])
        else:  # the CoP reached the end of the edge: corner b (k = 0) or a (k = 1)
            a, b = c.edge_corners()
            self._change(i, frozenset([b if k == 0 else a]), "to-corner", corner=CORNER_NAMES[b if k == 0 else a])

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
        released = (c.corners - corners) & self._corners_resting(ev, i) if c is not None and corners else frozenset()
        if released:
            ev_trial = self.evaluate(self.t, self.q, self.v, trial)
            acc = corner_normal_accelerations(ev_trial.feet[i], obj, ev_trial.v, ev_trial.a)
            if min(acc[k] for k in released) < -1e-6:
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
    def _touching_contacts(self) -> list[SoleContact | None]:
        """Contacts of the soles whose corners touch the support at the current state."""
        ev = self.evaluate(self.t, self.q, self.v, [None] * len(self.model.soles))
        out = []
        for i, fk in enumerate(ev.feet):
            corners = self._corners_at_surface(ev, i) if i not in self.compliant else frozenset()
            out.append(new_contact(fk, corners, ev.obj) if corners else None)
        return out

    def _corners_at_surface(self, ev: Evaluation, i: int) -> frozenset[int]:
        tol = self.settings.touch_tolerance + self.settings.gap_hysteresis
        return frozenset(k for k in range(4) if ev.gaps[i][k] <= tol
                         and self.obj.support.contains(ev.obj.to_object(ev.feet[i].p_corners[k])))

    def _corners_resting(self, ev: Evaluation, i: int) -> frozenset[int]:
        """Corners at the surface that are not moving away from it."""
        at = self._corners_at_surface(ev, i)
        if not at:
            return at
        vn = corner_normal_velocities(ev.feet[i], ev.obj, ev.v)
        return frozenset(k for k in at if vn[k] < 1e-9)

    def _force_tolerance(self) -> float:
        return 1e-9 * self.model.total_mass * GRAVITY

    def _settle(self) -> None:
        """Project drift away and make the contact set consistent at force level: release a
        pulling contact, turn a CoP outside the sole into an edge or corner contact, and add a
        corner at the surface that is pushed into it."""
        seen = {self._configuration()}
        self._slip_moving_contacts()
        for _ in range(12):
            self._project()
            before = list(self.contacts)
            ev = self.current()
            changed = False
            tol = self._force_tolerance()
            for i, (c, r) in enumerate(zip(self.contacts, ev.reactions)):
                if c is None:
                    continue
                proposal = consistent_corners(c, r.normal, r.margins, tol)
                if proposal != c.corners:
                    changed |= self._change(i, proposal, "lift-off" if not proposal else "settle")
                    continue
                joining = self._corners_resting(ev, i) - c.corners
                if joining:
                    acc = corner_normal_accelerations(ev.feet[i], ev.obj, ev.v, ev.a)
                    # at a switch to EDGE/CORNER the released corners' acceleration is zero up
                    # to round-off; only a clear push into the surface counts
                    joining = frozenset(k for k in joining if acc[k] < -1e-6)
                    if joining:
                        changed |= self._change(i, c.corners | joining, "settle")
                        continue
                changed |= self._settle_modes(i, c, ev, tol)
                if self.stop_reason is not None:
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

    def _slip_moving_contacts(self) -> None:
        """A sticking contact whose point slides (before the projection would zero it) slips.

        At new inputs (a co-simulation step's hold, `set_inputs`) the object's velocity jumps by
        the old hold's error, O(h^2) for a second-order hold: a sticking contact absorbs the jump
        (the projection) when friction could have given it over the step, a slip speed up to
        mu_s g h [choice], instead of slipping at every communication point."""
        if not self.modes:
            return
        ev = self.current()
        step = self._horizon - self.t if np.isfinite(self._horizon) else 0.0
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
            self.stop_reason = message + "; give the simulator a soft contact model to go on"
            self.events.append(EventRecord(self.t, "stop", self.model.soles[i].name, before, before,
                                           {"reason": self.stop_reason}))
            return
        self.contacts[i] = None
        self.compliant = self.compliant | {i}
        self.events.append(EventRecord(self.t, kind, self.model.soles[i].name, before, Character.NONE,
                                       {"reason": message, "resolution": "the sole goes on in compliant contact "
                                        "(spheres at its corners, soft_contact.py)"}))

    def _project(self) -> None:
        """Newton projection of q onto s^c = 0 and H-metric projection of v onto s_dot^c = 0."""
        if all(c is None for c in self.contacts):
            return
        pm = self.model.pin_model
        obj = self.obj.motion.at(self.t)
        for _ in range(6):
            feet = kinematics(self.model, self.data, self.q, self.v)
            rows = [r for r in self._mode_rows(feet, self.contacts, obj, self.v) if r is not None]
            err = np.concatenate([r.s for r in rows])
            if np.max(np.abs(err)) < 1e-14:
                break
            J = np.vstack([r.J for r in rows])
            self.q = pin.integrate(pm, self.q, -np.linalg.lstsq(J, err, rcond=None)[0])
        H, _ = mass_matrix_and_bias(self.model, self.data, self.q, self.v)
        feet = kinematics(self.model, self.data, self.q, self.v)
        rows = [r for r in self._mode_rows(feet, self.contacts, obj, self.v) if r is not None]
        J = np.vstack([r.J for r in rows])
        sdot = np.concatenate([r.s_dot for r in rows])
        dv, _ = solve_impact(H, J, -sdot)
        self.v = self.v + dv

    def _mode_rows(self, feet, contacts, obj, v) -> list:
        """Each contact's rows in its mode (the slip rows of a slipping contact), None if free."""
        return [rows_in_mode(c, constraint_rows(fk, c, obj, v), sole, self.friction) if c is not None else None
                for fk, c, sole in zip(feet, contacts, self.model.soles)]

    # -- impacts ---------------------------------------------------------------------------
    def _impact(self) -> None:
        """Plastic impact (19)+(21) with every sole that touches now, re-solved until consistent."""
        s = self.settings
        ev = self.evaluate(self.t, self.q, self.v)
        obj = ev.obj
        before = [c.character if c is not None else Character.NONE for c in self.contacts]
        proposed = list(self.contacts)
        impacting = []
        approach = 0.0
        for i, fk in enumerate(ev.feet):
            touching = self.contacts[i].corners if self.contacts[i] is not None else frozenset()
            if i in self.compliant:  # its spheres carry it: no rigid touch (it would be re-attached at once)
                continue
            new = self._corners_at_surface(ev, i) - touching
            if new:
                impacting.append(i)
                proposed[i] = new_contact(fk, touching | new, obj)
                approach = max(approach, -corner_normal_velocities(fk, obj, ev.v)[list(new)].min())
        if not impacting:
            # The gap function jumped: a corner already below the surface entered the support
            # region from the side. Side contact with the support is not modelled; go on.
            self.events.append(EventRecord(self.t, "side-entry", "", Character.NONE, Character.NONE))
            return
        # [choice] Poisson's restitution on the whole impulse of the impacting soles: their
        # restricted velocities all rebound by e (P = (1 + e) P_plastic), which can only lose
        # energy (KE loss = (1 - e^2) times the plastic loss); below settle_speed the impact is
        # plastic, so bounces end instead of going on for ever (Zeno).
        e = s.restitution if approach >= s.settle_speed else 0.0
        tol = self._force_tolerance() * 1e-3
        warnings: list[str] = []
        for _ in range(12):
            warnings.clear()
            rows = {i: r for i, r in enumerate(self._mode_rows(ev.feet, proposed, obj, ev.v)) if r is not None}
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
                margins = sole_reaction(self.model, i, ev.feet[i], proposed[i], rows[i].all_rows, obj, Pi).margins
                corners = consistent_corners(proposed[i], Pi[2], margins, tol)
                if not corners and i in impacting:
                    # [choice] A sticking impact whose normal impulse pulls would need sliding,
                    # which is not modelled: keep the contact and say so in the event log.
                    warnings.append(f"{self.model.soles[i].name}: normal impulse {Pi[2]:.4g} N s pulls "
                                    "(the impact would need sliding, not modelled); contact kept")
                    continue
                if corners != proposed[i].corners:
                    proposed[i] = new_contact(ev.feet[i], corners, obj) if corners else None
                    changed = True
                    continue
                for mode in self.modes:  # [choice] a sticking impulse outside the cone: a sliding impact
                    sliding = mode.impulse_outside_cone(proposed[i], i, rows[i].all_rows, Pi, tol)
                    if sliding is not None:
                        proposed[i] = sliding
                        changed = True
            if not changed:
                break
        else:
            raise RuntimeError(f"impact at t = {self.t} s: no consistent contact set after 12 re-solves")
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
            sole_impulses[self.model.soles[i].name] = (obj.R.T @ f, obj.R.T @ tq)
        P = np.concatenate(full)  # on every row of the sticking rows (a sliding contact's friction included)
        self.v = v_after
        self.contacts = proposed
        if e > 0:
            for i in impacting:
                self.contacts[i] = None
        self._bounced = frozenset(impacting) if e > 0 else frozenset()
        self.impacts.append(ImpactRecord(self.t, dv, impulse_world, sole_impulses, P, energy_lost, ev.v, v_after))
        for i in impacting:
            self._log("impact", i, before[i], impulse=impulse_world.copy(), warnings=list(warnings))


class _Segment:
    """One integration between restarts: scipy's DOP853 stepped one step at a time, the event
    functions (terminal, falling through zero) checked after every step and the earliest root
    located on the step's dense output with brentq, as solve_ivp does (xtol = rtol = 4 eps).

    `hit` is the earliest event (time, index) in the last step, or None; it is handled when the
    simulation reaches it, which may be in a later call of advance."""

    EPS = np.finfo(float).eps
    CRAWL_STEPS, CRAWL_SPAN = 200, 1e-6  # accepted steps, s: steps below 5e-9 s are a crawl

    def __init__(self, sim: Simulator, funcs, tags, stop, horizon: float, *, y0=None, t0=None, first_step=None):
        s = sim.settings
        self.sim, self.funcs, self.tags, self.stop = sim, funcs, tags, stop
        t0 = sim.t if t0 is None else t0
        y0 = np.concatenate([sim.q, sim.v]) if y0 is None else y0
        options = dict(rtol=s.rtol, atol=s.atol, max_step=s.max_step)
        if first_step is not None and first_step > 0 and horizon > t0:
            options["first_step"] = min(first_step, horizon - t0, s.max_step)  # else scipy's heuristic
        self.solver = make_solver(sim, t0, y0, horizon, **options)
        self.g = [f(t0, self.solver.y) for f in funcs]
        self.dense = None
        self.hit = None
        self.crawl = (t0, 0)  # (time of the last mark, accepted steps since)
        self.free_step = None  # s: see step(); what a restart for new inputs starts with (Simulator.set_inputs)

    @property
    def t(self) -> float:
        return self.solver.t

    @property
    def y(self) -> np.ndarray:
        return self.solver.y

    def step(self) -> None:
        sv = self.solver
        if sv.status == "finished":  # reached its bound with the inputs held: go on
            sv.t_bound, sv.status = np.inf, "running"
        free = sv.t + sv.h_abs < sv.t_bound  # a step its bound does not cut short
        message = sv.step()
        if sv.status == "failed":
            raise RuntimeError(f"integration failed at t = {sv.t} s: {message}")
        if free:
            self.free_step = sv.h_abs  # the error control's proposal after a step of its own size
        self.dense = sv.dense_output()
        g_new = [f(sv.t, sv.y) for f in self.funcs]
        roots = []
        for j, (g0, g1) in enumerate(zip(self.g, g_new)):
            if g0 >= 0 and g1 <= 0:  # direction -1, as find_active_events
                te = brentq(lambda t, f=self.funcs[j]: f(t, self.dense(t)), sv.t_old, sv.t,
                            xtol=4 * self.EPS, rtol=4 * self.EPS)
                roots.append((te, j))
        self.g = g_new
        self.hit = min(roots) if roots else None
        mark, steps = self.crawl
        self.crawl = (sv.t, 0) if sv.t - mark > self.CRAWL_SPAN else (mark, steps + 1)

    @property
    def crawling(self) -> bool:
        return self.crawl[1] > self.CRAWL_STEPS

    SOLVER_STATE = ("t", "y", "f", "h_abs", "t_old", "h_previous", "y_old", "status", "t_bound", "nfev")

    def state(self) -> dict:
        sv = self.solver
        out = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k in self.SOLVER_STATE
               for v in [getattr(sv, k)]}
        return {"solver": out, "tags": list(self.tags), "g": list(self.g), "dense": self.dense, "hit": self.hit,
                "crawl": self.crawl, "free_step": self.free_step}

    @classmethod
    def restore(cls, sim: Simulator, state: dict) -> "_Segment":
        """The segment of `state` (its stop function, never saved, is dropped)."""
        funcs = [sim._event_function(tag) for tag in state["tags"] if tag[0] != "stop"]
        tags = [tag for tag in state["tags"] if tag[0] != "stop"]
        keep = [j for j, tag in enumerate(state["tags"]) if tag[0] != "stop"]
        st = state["solver"]
        seg = cls(sim, funcs, tags, None, st["t_bound"], y0=st["y"], t0=st["t"])
        for k, v in st.items():
            setattr(seg.solver, k, v.copy() if isinstance(v, np.ndarray) else v)
        seg.g = [state["g"][j] for j in keep]
        seg.dense = state["dense"]
        hit = state["hit"]
        seg.hit = None if hit is None or hit[1] not in keep else (hit[0], keep.index(hit[1]))
        seg.crawl = state.get("crawl", (st["t"], 0))
        seg.free_step = state.get("free_step")
        return seg


def _same_kinematics(a, b, tol: float) -> bool:
    if a is b:
        return True
    return all(np.all(np.abs(x - y) <= tol * (1.0 + np.abs(y))) for x, y in  # np.allclose's test, cheaper
               ((a.p, b.p), (a.R, b.R), (a.v, b.v), (a.w, b.w), (a.a, b.a), (a.alpha, b.alpha)))


def _same_reference(a: JointReference, b: JointReference) -> bool:
    for x, y in zip((a.q_ref, a.dq_ref, a.tau_ff), (b.q_ref, b.dq_ref, b.tau_ff)):
        if callable(x) or callable(y):
            if x is not y:
                return False
        elif not np.array_equal(x, y):
            return False
    return True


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


def configuration_rate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dq/dt from Pinocchio's v: position rate R v_lin, quaternion rate 0.5 quat * (w, 0)."""
    x, y, z, w = q[3:7]
    R = pin.Quaternion(w, x, y, z).toRotationMatrix()
    u = np.array([x, y, z])
    omega = v[3:6]
    dquat = np.concatenate([0.5 * (w * omega + cross(u, omega)), [-0.5 * u @ omega]])
    return np.concatenate([R @ v[:3], dquat, v[6:]])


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
