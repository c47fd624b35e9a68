"""What agrees between the library and the FMUs, and how well (the README's claims, measured).

1. The demonstration: the library's run (`scenario("paper-drop").run`) and Flier.fmu through
   fmpy take one integration path (the integrator goes on across output and communication
   points while the inputs are held), so they have one event log, to the bit.
2. A sampled platform motion (PlatformMotion.fmu rolling the support) is seen by the flier as a
   second-order hold per communication step; its event times converge to those of the library
   run with the exact motion as the step shrinks, the first touch-down at third order.
"""
import math

import numpy as np
import pytest
from test_fmu import Slave

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT, DEMO_POSTURE
from flier_model.objects import ContactObject, ObjectKinematics, PrescribedMotion, rpy_to_matrix
from flier_model.ports import PLATFORM_SIGNALS
from flier_model.results import run_and_record
from flier_model.scenarios import scenario
from flier_model.simulator import Simulator, place_on_object, support_under_sole
from flier_model.soft_contact import SoftContact, SoftContactLaw
from flier_model.spatial import GRAVITY

# -- 1. the demonstration: one event log -----------------------------------------------------

H = 0.001  # s, the demo's communication step (co_sim/cases/paper_drop.toml)


@pytest.fixture(scope="module")
def library():
    return scenario("paper-drop").run(dt=H, progress=False)


def test_the_demo_has_the_documented_event_log(library):
    log = [(e.kind, e.sole, e.before.name, e.after.name) for e in library.events]
    rocking = [("impact", "right_foot", "CORNER", "CORNER"), ("lift-off", "right_foot", "CORNER", "NONE"),
               ("impact", "right_foot", "NONE", "EDGE"), ("settle", "right_foot", "EDGE", "CORNER")]
    assert log[:15] == [("impact", "right_foot", "NONE", "FULL"), ("to-edge", "right_foot", "FULL", "EDGE"),
                        ("to-corner", "right_foot", "EDGE", "CORNER")] + rocking * 3
    # then the sole, pivoting on its corner, is dragged along the support: lift-off and re-touch
    # alternate within microseconds until the run stops (the no-slip contact cannot slide)
    drag = log[15:-1]
    assert drag[0][0] == "lift-off" and {k for k, *_ in drag} == {"lift-off", "impact"}
    assert log[-1][0] == "stop" and library.events[-1].t - library.events[15].t < 1e-5
    times = [e.t for e in library.events]
    for k, documented in ((0, 0.145191357), (1, 0.710068615), (2, 1.122672665), (15, 1.310902743)):
        assert abs(times[k] - documented) < 1e-9
    assert len(library.impacts) == 1 + 2 * 3 + len([k for k, *_ in drag if k == "impact"])  # a tap: two instants


@pytest.fixture(scope="module")
def library_soft():
    """The demonstration as the FMU runs it: the same, with the soft contact of every body part
    (the FMU always has it); to 1.35 s, past where the rigid sole goes compliant."""
    sc = scenario("paper-drop")
    sink = CoSimFlier(sc.model).values["soft.sink"]  # the FMU's default law
    law = SoftContactLaw.sinking(sc.model.total_mass * GRAVITY, sink)
    sim = Simulator(sc.model, sc.obj, sc.q, sc.v, soft=SoftContact.of_model(sc.model, law))
    return run_and_record(sim, 1.35, dt=H, progress=False)


def test_the_fmu_through_fmpy_has_the_librarys_event_log(fmus, library_soft):
    """Flier.fmu at 1 ms steps to 1.35 s: after every step, the number of events and impacts, the
    time of the last event and of the last impact, and both soles' contact characters equal
    what the library's log says for that instant (times to 1e-12 s; measured: equal to the bit)."""
    library = library_soft
    t_stop = 1.35
    log = list(library.events)
    s = Slave(fmus["Flier"], "flier").setup()
    s.set("friction.model", 0)  # the paper's no-slip contact, as the library's demonstration
    s.start()
    n = int(round(t_stop / H))
    seen = []
    for k in range(n):
        s.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        t = (k + 1) * H
        upto = [e for e in log if e.t <= t]
        assert s.get("events") == len(upto), t
        if not upto:
            continue
        assert abs(s.get("event.time") - upto[-1].t) <= 1e-12, t
        impacts = [e for e in upto if e.kind == "impact"]
        assert s.get("impacts") == len({e.t for e in impacts}) == len([i for i in library.impacts if i.t <= t])
        assert abs(s.get("impact.time") - impacts[-1].t) <= 1e-12
        for sole in ("right_foot", "left_foot"):
            last = [e for e in upto if e.sole == sole]
            if last and last[-1].kind == "compliant":
                continue  # a compliant sole reports what its corner spheres touch, not the rigid log
            assert s.get(f"{sole}.contact") == (int(last[-1].after) if last else 0), (t, sole)
        seen.append((s.get("events"), s.get("event.time")))
    s.close()
    assert seen[-1] == (len(log), log[-1].t)  # every event of the log was seen, the last lift-off too


def test_the_fmu_core_event_log_does_not_depend_on_the_communication_step(library_soft):
    """The FMU's own event log (kinds, soles, characters, times) at irregular steps of 2 to 30 ms
    equals the library's: with held inputs the integration does not restart at communication
    points."""
    log = [(e.t, e.kind, e.sole, e.before, e.after) for e in library_soft.events]
    t_stop = 1.35
    core = paper_demo_core()
    assert core.initialize(0.0) == []
    t = 0.0
    for h in np.random.default_rng(7).uniform(0.002, 0.03, size=120):
        assert core.step(t, float(h)) == []
        t += float(h)
        if t > t_stop:
            break
    assert t > t_stop
    assert [(e.t, e.kind, e.sole, e.before, e.after) for e in core.events if e.t <= t_stop] == log


# -- 2. a sampled platform motion: convergence with the step ---------------------------------

ROLL, PERIOD = 0.1, 1.0  # rad, s: the support rolls 0.1 sin(2 pi t / 1 s) about x


def rolling(t: float) -> ObjectKinematics:
    """The exact motion (the library's reference): R = Rx(roll(t)), its rate and acceleration."""
    w = 2 * math.pi / PERIOD
    r, dr, ddr = ROLL * math.sin(w * t), ROLL * w * math.cos(w * t), -ROLL * w * w * math.sin(w * t)
    z = np.zeros(3)
    return ObjectKinematics(z, rpy_to_matrix(r, 0.0, 0.0), z, np.array([dr, 0.0, 0.0]), z, np.array([ddr, 0.0, 0.0]))


def exact_run(t_end: float) -> Simulator:
    """The library with the exact rolling motion, placed as Flier.fmu places itself."""
    model = paper_humanoid(q_reference=DEMO_POSTURE)
    obj = ContactObject(PrescribedMotion(rolling))
    q, v = place_on_object(model, obj, height=DEMO_DROP_HEIGHT)
    sim = Simulator(model, ContactObject(obj.motion, support_under_sole(model, q, obj, "right_foot")), q, v)
    sim.advance(t_end)
    return sim


@pytest.fixture(scope="module")
def exact():
    sim = exact_run(0.23)
    kinds = [(e.kind, e.after.name) for e in sim.events]
    assert kinds == [("impact", "CORNER"), ("impact", "EDGE"), ("impact", "FULL"), ("to-edge", "EDGE")]
    return [e.t for e in sim.events]


def paper_demo_core() -> CoSimFlier:
    """The FMU's core with the demonstration's defaults and the paper's no-slip contact."""
    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), initial_height=DEMO_DROP_HEIGHT, support=1)
    assert core.set("friction.model", 0)
    return core


def fmu_events(fmus, h: float, t_end: float):
    """PlatformMotion.fmu -> Flier.fmu through fmpy (Jacobi, step h): the time of the impact
    that makes the sole FULL and of its change to EDGE, as the flier reports them."""
    deck = Slave(fmus["PlatformMotion"], "deck").init(**{"roll.amplitude": ROLL, "roll.period": PERIOD})
    flier = Slave(fmus["Flier"], "flier").setup()
    flier.set("friction.model", 0)  # the paper's no-slip contact, as the library's run
    for name in PLATFORM_SIGNALS:
        flier.set(name, deck.get(name))
    flier.start()
    full = edge = None
    k = 0
    while k * h < t_end - 1e-12:
        for name in PLATFORM_SIGNALS:
            flier.set(name, deck.get(name))
        for fmu in (flier, deck):
            fmu.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        k += 1
        contact = flier.get("right_foot.contact")
        if full is None and contact == 1:
            full = flier.get("impact.time")
        if full is not None and edge is None and contact == 2:
            edge = flier.get("event.time")
    deck.close()
    flier.close()
    return full, edge


def test_a_sampled_platform_motion_converges_with_the_step_through_fmpy(fmus, exact):
    """The FULL impact (the third, 0.6 ms after the first touch) and the to-edge 77 ms later,
    against the library with the exact motion. Measured errors at 10, 5, 2 ms: 4.6e-8, 3.6e-9,
    1.8e-9 s (impact); 1.9e-6, 1.6e-7, 2.2e-8 s (to-edge; below that it no longer shrinks
    steadily, 9.4e-8 s at 1 ms, the same with rtol 1e-12: the sampling's, not the integrator's)."""
    bounds = {0.01: (1e-7, 3e-6), 0.005: (1e-8, 3e-7), 0.002: (4e-9, 2e-7)}
    for h, (b_full, b_edge) in bounds.items():
        full, edge = fmu_events(fmus, h, 0.23)
        assert abs(full - exact[2]) <= b_full, (h, full - exact[2])
        assert abs(edge - exact[3]) <= b_edge, (h, edge - exact[3])


def test_a_sampled_touch_down_is_off_by_the_holds_third_order_error(exact):
    """In free flight only the hold's own error since the last communication point counts: the
    first touch-down's error is c s^3, s the time from the last communication point to it
    (measured c = 0.22..0.24 s^-2: jerk of the support under the corner over 6, over the speed
    of approach). Through the FMU's core, whose event log shows every impact."""
    from flier_model.platforms import PlatformMotion
    touch = exact[0]
    errors = {}
    for h in (0.01, 0.005, 0.002, 0.001, 0.0005):
        deck = PlatformMotion()
        deck.set("roll.amplitude", ROLL)
        deck.set("roll.period", PERIOD)
        assert deck.initialize(0.0) == []
        core = paper_demo_core()
        k = 0
        while not core.initialized or not core.events:
            for name in PLATFORM_SIGNALS:
                core.set(name, deck.get(name))
            if not core.initialized:
                assert core.initialize(0.0) == []
                continue
            assert core.step(k * h, h) == [] and deck.step(k * h, h) == []
            k += 1
        s = touch - math.floor(touch / h) * h
        errors[h] = abs(core.events[0].t - touch)
        assert errors[h] <= 0.3 * s ** 3, (h, errors[h], s)
    assert errors[0.0005] < 1e-10 < 1e-8 < errors[0.01]


def test_a_polynomial_platform_motion_is_held_across_communication_points():
    """A platform accelerating at constant rates (x, z and yaw ramps) continues the running hold
    at every communication point: no restart, so the event log and the state do not depend on
    the step (1 ms, 10 ms, irregular: equal to the bit)."""
    from flier_model.platforms import PlatformMotion
    rng = np.random.default_rng(11)
    runs = []
    for steps in ([0.001] * 300, [0.01] * 30, list(rng.uniform(0.001, 0.02, size=40))):
        deck = PlatformMotion()
        for name, value in {"x.ramp": 0.5, "z.ramp": 1.0, "yaw.ramp": 0.2}.items():
            deck.set(name, value)
        assert deck.initialize(0.0) == []
        core = paper_demo_core()
        t = 0.0
        for k, h in enumerate(steps):
            for name in PLATFORM_SIGNALS:
                core.set(name, deck.get(name))
            if k == 0:
                assert core.initialize(0.0) == []
            h = min(h, 0.3 - t)
            assert core.step(t, h) == [] and deck.step(t, h) == []
            t += h
            if t >= 0.3 - 1e-12:
                break
        runs.append(([(e.t, e.kind, e.after) for e in core.events], core.sim.q.copy()))
    assert [kind for _, kind, _ in runs[0][0]] == ["impact"]
    for events, q in runs[1:]:
        assert events == runs[0][0]
        assert np.max(np.abs(q - runs[0][1])) < 1e-12
