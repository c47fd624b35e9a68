"""The flier as a co-simulation slave, without any FMI code.

`CoSimFlier` declares its ports once (name, kind, causality, unit, description, default), as a
Drake system declares its ports; holds their values; validates what it is given; and steps the
hybrid simulation from one communication point to the next with the platform moving by a
second-order hold of its inputs. The pythonfmu class in `fmu_src/` only maps FMI calls onto
it, so everything here is tested without building an FMU.

Problems never raise: they are collected as messages (`problems`) and the next step refuses
to run until they are fixed, so a master gets a clear message and a non-OK status, and the
state is not touched.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .friction import Friction
from .model import FlierModel
from .objects import ContactObject, SecondOrderHold, SupportRegion
from .platform_consistency import PlatformConsistency
from .ports import PLATFORM_SIGNALS, PLATFORM_UNITS, POSE, Port, PortValues
from .results import snapshot
from .simulator import JointReference, Settings, Simulator, place_on_object, support_under_sole
from .soft_contact import SoftContact, SoftContactLaw
from .spatial import GRAVITY
from .zmp import reaction_at_object

MAX_FRICTION = 5.0  # a coefficient above this is a typing error, not a surface
MAX_INITIAL_HEIGHT = 10.0  # m: a drop from higher is a typing error (1e308 gave com.z = inf), not a fall
# Coulomb friction at the soles wherever a body stands (docs/friction-solve.md); the paper's
# demonstration keeps its no-slip contact as a case parameter (co_sim/cases/paper_drop.toml).
DEFAULT_FRICTION_MODEL = 1
DEFAULT_SINK = SoftContactLaw().static_penetration(70.53 * GRAVITY)  # m: the paper humanoid's, 3.8 mm
# The relative tolerances a master may ask for (fmi2SetupExperiment): below 1e-12 DOP853's
# error estimate is round-off; above 1e-4 the contact logic's force and settling tests, which
# are scaled for an accurate trajectory, no longer hold.
TOLERANCE_RANGE = (1e-12, 1e-4)
INTEGRATOR_CODES = ("dop853", "rosenbrock", "auto")  # the parameter `integrator`: Settings.integrator by index


def soft_contact_of(model: FlierModel, values: dict) -> SoftContact:
    """The FMU's soft contact: spheres on every link, the law from `soft.sink` (one sphere carries
    the whole weight at that penetration), `soft.dissipation` and `soft.friction`."""
    law = SoftContactLaw.sinking(model.total_mass * GRAVITY, values["soft.sink"],
                                 dissipation=values["soft.dissipation"], friction=values["soft.friction"])
    return SoftContact.of_model(model, law)


DEFAULT_PLATFORM_HOLD = 2   # `platform.hold`: the second-order hold (3: third order, docs/fmus.md)


class CoSimFlier(PortValues):
    """A flier model stepped between communication points.

    Args:
        model: the flier (its q_reference is the default joint reference and posture).
        initial_height: default of `initial.height` (m).
        support: default `support` code.
        friction_model: default of `friction.model` (1: Coulomb friction at the soles).
        settings: numerical settings of the hybrid simulation.
    """

    def __init__(self, model: FlierModel, *, initial_height: float = 0.0, support: int = 3,
                 settings: Settings = Settings(), friction_model: int = DEFAULT_FRICTION_MODEL):
        self.model = model
        self.settings = settings
        self._still_signals = None  # the platform signals of the running still hold (see _platform)
        self._platform_samples: dict = {}  # t -> the sampled (a, alpha) of the last two holds (_platform_hold)
        n = model.n
        j = range(1, n + 1)
        q0 = model.q_reference
        ports = [Port(name, "real", "input", unit, "platform frame motion, world axes")
                 for name, unit in zip(PLATFORM_SIGNALS, PLATFORM_UNITS)]
        ports += [Port(f"q_ref[{i}]", "real", "input", "rad", f"reference angle of joint {i}", float(q0[i - 1]))
                  for i in j]
        ports += [Port(f"dq_ref[{i}]", "real", "input", "rad/s", f"reference rate of joint {i}") for i in j]
        ports += [Port(f"tau_ff[{i}]", "real", "input", "N.m", f"feed-forward torque of joint {i}") for i in j]
        ports += [Port(f"k[{i}]", "real", "parameter", "N.m/rad", f"PD stiffness of joint {i}", float(model.k[i - 1]),
                       min=0.0) for i in j]
        ports += [Port(f"b[{i}]", "real", "parameter", "N.m.s/rad", f"PD damping of joint {i}", float(model.b[i - 1]),
                       min=0.0) for i in j]
        ports += [
            Port("initial.height", "real", "parameter", "m",
                 "clearance of the lowest sole corner above the support at t0", initial_height,
                 min=0.0, max=MAX_INITIAL_HEIGHT),
            Port("initial.x", "real", "parameter", "m", "torso position in the platform frame at t0"),
            Port("initial.y", "real", "parameter", "m", "torso position in the platform frame at t0"),
            Port("initial.yaw", "real", "parameter", "rad", "heading of the first sole in the platform frame at t0"),
        ]
        ports += [Port(f"initial.q[{i}]", "real", "parameter", "rad", f"angle of joint {i} at t0", float(q0[i - 1]))
                  for i in j]
        ports += [Port(f"initial.dq[{i}]", "real", "parameter", "rad/s", f"rate of joint {i} at t0") for i in j]
        ports += [
            Port("support", "integer", "parameter", "", "1: support under the first (right) sole only, 2: the second "
                 "(left) only, 3: every sole", support, min=1, max=3),
            Port("restitution", "real", "parameter", "", "normal restitution of impacts (0 = plastic)", 0.0,
                 min=0.0, max=1.0),
            Port("friction.model", "integer", "parameter", "", "1: Coulomb friction at the rigid soles (stick and "
                 "slip), 0: no slip (the paper's durable contact)", friction_model, min=0, max=1),
            Port("friction.static", "real", "parameter", "", "static Coulomb coefficient of the soles on the platform "
                 "(>= friction.kinetic)", Friction.static, min=0.0, max=MAX_FRICTION),
            Port("friction.kinetic", "real", "parameter", "",
                 "kinetic Coulomb coefficient of the soles on the platform", Friction.kinetic,
                 min=0.0, max=MAX_FRICTION),
            Port("soft.sink", "real", "parameter", "m", "penetration at which one contact sphere carries the whole "
                 "body's weight: sets the Hunt-Crossley stiffness k = m g / sink^1.5", DEFAULT_SINK, min=1e-6, max=0.1),
            Port("soft.dissipation", "real", "parameter", "s/m", "Hunt-Crossley dissipation alpha (restitution "
                 "0.58 at 1 m/s with 1)", SoftContactLaw.dissipation, min=0.0),
            Port("soft.friction", "real", "parameter", "", "Coulomb coefficient of the body's contact spheres",
                 SoftContactLaw.friction, min=0.0, max=MAX_FRICTION),
            Port("soft.soles", "integer", "parameter", "", "1: the soles are soft too (spheres at their corners), "
                 "0: rigid soles (the paper's contact)", 0, min=0, max=1),
            Port("reference.hold", "integer", "parameter", "", "1: over each step q_ref moves at dq_ref from its "
                 "value at the step's start (a first-order hold of the joint references), 0: q_ref held",
                 1, min=0, max=1),
            Port("platform.hold", "integer", "parameter", "", "2: over each step the platform moves by the "
                 "second-order hold of its inputs (pose, twist, acceleration), 3: a third-order hold, its jerk the "
                 "change of the sampled accelerations since the step before over that step's length",
                 DEFAULT_PLATFORM_HOLD, min=2, max=3),
            Port("integrator", "integer", "parameter", "", "0: DOP853 (explicit), 1: ROS34PW2 (linearly implicit), "
                 "2: per segment the one that costs less (docs/integrators.md)",
                 INTEGRATOR_CODES.index(settings.integrator), min=0, max=len(INTEGRATOR_CODES) - 1),
        ]
        self.sim: Simulator | None = None
        self.start_time = 0.0  # what event.time and impact.time hold before the first event and impact
        self.platform_check = PlatformConsistency()
        self.warnings: list[str] = []  # what the last step found suspicious but ran with (drained by the FMU)
        self._family: dict[str, tuple[str, ...]] = {}  # "k" -> ("k[1]", ..., "k[n]"), built once (_vector)
        super().__init__(ports + self._output_ports())
        self._outputs = frozenset(p.name for p in self.ports if p.causality == "output")
        self.support: SupportRegion | None = None
        self._data = model.pin_model.createData()

    def _output_ports(self) -> list[Port]:
        n = self.model.n
        out = [Port(f"q[{i}]", "real", "output", "rad", f"angle of joint {i}") for i in range(1, n + 1)]
        out += [Port(f"dq[{i}]", "real", "output", "rad/s", f"rate of joint {i}") for i in range(1, n + 1)]
        out += [Port(f"tau[{i}]", "real", "output", "N.m", f"drive torque of joint {i}") for i in range(1, n + 1)]
        for name, unit in zip(POSE, ("m",) * 3 + ("rad",) * 3):
            out.append(Port(f"base.{name}", "real", "output", unit, "torso mass centre, world (angles Z-Y-X)"))
        for name, unit in zip(("vx", "vy", "vz", "wx", "wy", "wz"), ("m/s",) * 3 + ("rad/s",) * 3):
            out.append(Port(f"base.{name}", "real", "output", unit,
                            "torso mass-centre velocity and angular velocity, world"))
        for name, unit in zip(("x", "y", "z", "vx", "vy", "vz"), ("m",) * 3 + ("m/s",) * 3):
            out.append(Port(f"com.{name}", "real", "output", unit, "whole-body mass centre, world"))
        for name in ("zmp.x", "zmp.y", "cop.x", "cop.y"):
            out.append(Port(name, "real", "output", "m", "platform frame, on its surface (0 in flight: see zmp.valid)"))
        for sole in self.model.soles:
            s = sole.name
            out.append(Port(f"{s}.contact", "integer", "output", "", "0 none, 1 full sole, 2 edge, 3 corner"))
            out.append(Port(f"{s}.m", "integer", "output", "", "number of restricted coordinates"))
            for name, unit in zip(("fx", "fy", "fz", "tx", "ty", "tz"), ("N",) * 3 + ("N.m",) * 3):
                out.append(Port(f"{s}.{name}", "real", "output", unit,
                                "reaction on the foot at the sole centre, platform axes"))
            out.append(Port(f"{s}.rotation", "real", "output", "rad",
                            "free rotation about the edge (EDGE) or tilt (CORNER)"))
            out.append(Port(f"{s}.slip", "integer", "output", "", "1 while the sole's contact slips, 0 while it sticks "
                            "or is free"))
            out.append(Port(f"{s}.slip_speed", "real", "output", "m/s", "slip speed of the sole's contact point "
                            "relative to the platform"))
        out.append(Port("events", "integer", "output", "", "number of entries in the event log so far"))
        out.append(Port("event.time", "real", "output", "s", "time of the last event-log entry, located to 1e-9 s "
                        "(the start time while events = 0)"))
        out.append(Port("impacts", "integer", "output", "", "number of impacts so far"))
        out.append(Port("impact.time", "real", "output", "s", "time of the last impact (the start time while "
                        "impacts = 0)"))
        for a in "xyz":
            out.append(Port(f"impulse.{a}", "real", "output", "N.s", "total impulse of the last impact, world axes"))
        for name, unit in zip(("fx", "fy", "fz", "tx", "ty", "tz"), ("N",) * 3 + ("N.m",) * 3):
            out.append(Port(f"platform_wrench.{name}", "real", "output", unit,
                            "wrench of the flier on the platform at the platform origin, world axes"))
        out.append(Port("energy.kinetic", "real", "output", "J", "kinetic energy, world frame"))
        out.append(Port("energy.potential", "real", "output", "J", "potential energy m g z_com"))
        out.append(Port("fallen", "integer", "output", "", "1 while a body part other than the feet touches the "
                        "platform, else 0"))
        out.append(Port("soft.contacts", "integer", "output", "", "number of the body's contact spheres touching"))
        out.append(Port("soft.penetration", "real", "output", "m", "deepest penetration of a contact sphere"))
        out.append(Port("zmp.valid", "integer", "output", "", "1 while a reaction acts on the body (zmp.* and cop.* "
                        "are defined), 0 in flight"))
        return out

    # -- values ----------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        return self.sim is not None

    def set_tolerance(self, tolerance: float) -> str | None:
        """The master's relative tolerance (fmi2SetupExperiment) for the integrator, before
        initialisation: rtol = tolerance, atol = tolerance / 10 (the ratio of the defaults) to 15
        significant digits, so the default given explicitly is the default to the bit (1e-10 / 10
        is 1.0000000000000001e-11). Returns why it is refused, or None."""
        lo, hi = TOLERANCE_RANGE
        if not (isinstance(tolerance, float) and math.isfinite(tolerance) and lo <= tolerance <= hi):
            return (f"tolerance {tolerance!r} is outside [{lo:g}, {hi:g}]: give a relative tolerance in that range, "
                    f"or none for the default {Settings.rtol:g}")
        self.settings = replace(self.settings, rtol=tolerance, atol=float(f"{tolerance / 10:.15g}"))
        return None

    def _vector(self, prefix: str) -> np.ndarray:
        names = self._family.get(prefix)
        if names is None:
            names = self._family[prefix] = tuple(f"{prefix}[{i}]" for i in range(1, self.model.n + 1))
        return np.fromiter(map(self.values.__getitem__, names), float, len(names))

    def _platform_hold(self, t: float) -> SecondOrderHold:
        """The platform's hold from t on: second order, or (`platform.hold` = 3) third order, its
        jerks from the sample before t (`_platform_samples`; none: zero, a second-order start)."""
        v = [self.values[s] for s in PLATFORM_SIGNALS]
        a, alpha = np.array(v[12:15]), np.array(v[15:18])
        samples = {s: x for s, x in self._platform_samples.items() if s < t}  # a rollback forgets the later ones
        jerk = angular_jerk = (0.0, 0.0, 0.0)
        if self.values["platform.hold"] == 3 and samples:
            before = max(samples)
            a_before, alpha_before = samples[before]
            jerk, angular_jerk = (a - a_before) / (t - before), (alpha - alpha_before) / (t - before)
        samples[t] = (a, alpha)
        self._platform_samples = {s: samples[s] for s in sorted(samples)[-2:]}
        return SecondOrderHold(t, v[0:3], v[3:6], v[6:9], v[9:12], a, alpha, jerk, angular_jerk)

    def _platform(self, t: float) -> ContactObject:
        """The object of a step from t: the platform's hold on the support. A still platform whose
        signals have not changed is the object the simulator runs with (its hold does not depend
        on t), so the held inputs are recognised at once."""
        signals = tuple(map(self.values.__getitem__, PLATFORM_SIGNALS))
        running = self.sim.obj
        if signals == self._still_signals and running.support is self.support and running.motion.is_still():
            return running
        obj = ContactObject(self._platform_hold(t), self.support)
        self._still_signals = signals if obj.motion.is_still() else None
        return obj

    # -- simulation ------------------------------------------------------------------------
    def initialize(self, t0: float) -> list[str]:
        """Build the initial state relative to the platform at t0 (inputs as set now)."""
        if self.problems or self.consistency():
            return list(self.problems.values()) + self.consistency()
        try:
            motion = self._platform_hold(t0)
            ground = ContactObject(motion)
            values = self.values
            q, v = place_on_object(self.model, ground, joints=self._vector("initial.q"), dq=self._vector("initial.dq"),
                                   x=values["initial.x"], y=values["initial.y"], yaw=values["initial.yaw"],
                                   height=values["initial.height"], t=t0)
            code = int(self.values["support"])
            self.support = (SupportRegion.plane() if code == 3 or len(self.model.soles) < 2 else
                            support_under_sole(self.model, q, ground, self.model.soles[code - 1].name, t=t0))
            self.sim = self._simulator(ContactObject(motion, self.support), q, v, t0)
            self.start_time = t0
            self.platform_check = PlatformConsistency()
            self.platform_check.check(t0, self.values)
            self._still_signals = None
            self._update_outputs()
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            self.sim = None
            return [f"initialisation failed: {exc}"]
        return []

    def _simulator(self, obj: ContactObject, q, v, t: float, contacts=None) -> Simulator:
        """A simulator with the parameters as they are now (gains, restitution, friction, soft contact)."""
        values = self.values
        settings = Settings(**{**self.settings.__dict__, "restitution": values["restitution"],
                               "integrator": INTEGRATOR_CODES[int(values["integrator"])]})
        friction = Friction(values["friction.static"], values["friction.kinetic"]) if values["friction.model"] else None
        compliant = frozenset(range(len(self.model.soles))) if values["soft.soles"] else frozenset()
        return Simulator(self.model, obj, q, v, t=t, contacts=contacts, reference=self._reference(t),
                         k=self._vector("k"), b=self._vector("b"), settings=settings,
                         soft=soft_contact_of(self.model, values), friction=friction, compliant_soles=compliant)

    def consistency(self) -> list[str]:
        """Problems between parameters that their bounds cannot state (checked at initialisation)."""
        v = self.values
        if not v["friction.model"]:
            typed = [name for name in ("friction.static", "friction.kinetic") if v[name] != self.port[name].start]
            if typed:
                return [f"{' and '.join(f'{n} = {v[n]:g}' for n in typed)} set while friction.model = 0 (no slip), "
                        "which ignores it: set friction.model = 1 to use it, or leave it at its default"]
        if v["friction.kinetic"] > v["friction.static"]:
            return [f"friction.kinetic = {v['friction.kinetic']:g} exceeds friction.static = {v['friction.static']:g}; "
                    "the kinetic coefficient must not exceed the static one"]
        return []

    def _reference(self, t: float) -> JointReference:
        """The joint references of a step from t: a first-order hold by default (`reference.hold`),
        so that the PD law's reference angle and rate agree over the step and the drive torques
        do not jump at each communication point by k dq_ref h."""
        return JointReference(self._vector("q_ref"), self._vector("dq_ref"), self._vector("tau_ff"),
                              origin=t if self.values["reference.hold"] else None)

    def step(self, t: float, h: float) -> list[str]:
        """Advance from communication point t by h seconds. Returns the problems (empty: done).

        The platform moves by the hold of its inputs at t (`platform.hold`). When the inputs continue
        the motion and references the running integration uses (a still platform, held joint
        references: `Simulator.set_inputs`), the integration goes on across t without a restart,
        so the trajectory does not depend on the communication step; otherwise it restarts at t."""
        refusals = self.step_refusals(t, h, self.sim.t if self.sim is not None else None)
        if refusals:
            return refusals
        if self.sim.stopped is not None:
            return [f"the simulation stopped at t = {self.sim.t} s: {self.sim.stopped.message}"]
        saved = self.sim.get_state()
        try:
            self.sim.set_inputs(self._platform(self.sim.t), self._reference(self.sim.t), t + h)
            status = self.sim.advance(t + h)
            self._update_outputs()
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            self.sim.set_state(saved)  # a refused step leaves the state as it was
            return [f"step from t = {t} s failed: {exc}"]
        self.warnings += self.platform_check.check(t, self.values)
        if status.stopped:
            return [f"the simulation stopped at t = {self.sim.t} s: {status.message}"]
        return []

    def _update_outputs(self) -> None:
        sim = self.sim
        ev = sim.reached()
        snap = snapshot(self.model, self._data, ev, sim.contacts, sim.soft)
        del snap["t"]
        outputs = self._outputs
        if snap.keys() <= outputs:  # always, for this model's snapshot: one set test in C
            self.values.update(snap)
        else:
            self.values.update((name, value) for name, value in snap.items() if name in outputs)
        # Every Real output finite (masters such as OMSimulator drop a row holding a NaN): what is
        # undefined holds a documented value, and an Integer output says when it is defined.
        points = ("zmp.x", "zmp.y", "cop.x", "cop.y")
        self.values["zmp.valid"] = int(all(math.isfinite(self.values[name]) for name in points))
        if not self.values["zmp.valid"]:
            self.values.update(dict.fromkeys(points, 0.0))
        self.values["events"] = len(sim.events)
        self.values["event.time"] = sim.events[-1].t if sim.events else self.start_time
        self.values["impacts"] = len(sim.impacts)
        last = sim.impacts[-1] if sim.impacts else None
        self.values["impact.time"] = last.t if last else self.start_time
        for a, x in zip("xyz", last.impulse if last else np.zeros(3)):
            self.values[f"impulse.{a}"] = float(x)
        f, m = reaction_at_object(ev)
        for name, x in zip(("fx", "fy", "fz", "tx", "ty", "tz"), np.concatenate([-f, -m])):
            self.values[f"platform_wrench.{name}"] = float(x)

    @property
    def events(self):
        return self.sim.events if self.sim is not None else []

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"values": dict(self.values), "problems": dict(self.problems), "settings": self.settings,
                "sim": self.sim.get_state() if self.sim is not None else None, "support": self.support,
                "start_time": self.start_time, "platform_samples": dict(self._platform_samples)}

    def set_state(self, state: dict) -> None:
        self._still_signals = None
        self.platform_check.previous = None  # the held inputs of another time
        self.values = dict(state["values"])
        self.problems = dict(state["problems"])
        self.support = state["support"]
        self.settings = state.get("settings", self.settings)
        self.start_time = state.get("start_time", self.start_time)
        # the samples before the saved time (the hold rebuilt below is the saved one's: its jerk from them)
        self._platform_samples = {s: x for s, x in state.get("platform_samples", {}).items()
                                  if state["sim"] is None or s < state["sim"]["t"]}
        if state["sim"] is None:
            self.sim = None
        else:
            sim = state["sim"]  # the parameters may differ from those the current simulator was made with
            self.sim = self._simulator(ContactObject(self._platform_hold(sim["t"]), self.support), sim["q"], sim["v"],
                                       sim["t"], contacts=sim["contacts"])
            self.sim.set_state(sim)
