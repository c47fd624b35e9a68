"""ROS34PW2 (Settings.integrator, flier_model/integrators) on the library's bodies: the touch-down
instant of the paper drop against sqrt(2h/g), the standing humanoid of the ship case (B2's body)
on still ground and on the deck against DOP853, its W's fastest rate against the right-hand
side's Jacobian by differences, and a restored state that continues bit for bit."""
import math
from pathlib import Path

import numpy as np
import pytest
import tomllib

from flier_model.integrators.events import integrator_kind
from flier_model.integrators.stiffness import ContactPDW
from flier_model.simulator import Settings, Simulator

ROOT = Path(__file__).resolve().parent.parent
SHIP_CASE = ROOT / "co_sim" / "cases" / "ship_sea_state_5.toml"
STEP = 0.01


def paper_drop():
    from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT
    from flier_model.scenarios import scenario

    return scenario("paper-drop"), math.sqrt(2 * DEMO_DROP_HEIGHT / 9.81)


@pytest.mark.parametrize("integrator", ["rosenbrock", "auto"])
def test_touch_down_instant_to_1e9_s(integrator):
    s, exact = paper_drop()
    sim = Simulator(s.model, s.obj, s.q, s.v, reference=s.reference, settings=Settings(integrator=integrator))
    sim.advance(exact + 0.002)
    assert sim.impacts, "no impact"
    assert abs(sim.impacts[0].t - exact) < 1e-9


def ship_flier(integrator: str, ship: bool, tolerance: float = 1e-6, stepper: str = "auto"):
    """B2's body (the ship case's parameters) as the library's CoSimFlier on ShipDeck's core (or
    on still ground), initialised at t = 0 and stepped 0.3 s; returns (flier, step n windows)."""
    from flier_model.cosim import CoSimFlier
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import DEMO_POSTURE, POSTURES
    from flier_model.platforms import ShipDeck

    specs = {Path(f["path"]).stem: f for f in tomllib.loads(SHIP_CASE.read_text())["fmu"]}
    flier = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), settings=Settings(integrator=integrator,
                                                                                 stepper=stepper))
    deck = ShipDeck() if ship else None
    for core, spec in ((flier, specs["Flier"]), (deck, specs["ShipDeck"])):
        for name, value in (spec["parameters"].items() if core is not None else ()):
            values = POSTURES[value] if isinstance(value, str) else value  # a family, as the master writes it out
            pairs = [(f"{name}[{i + 1}]", x) for i, x in enumerate(values)] if np.ndim(values) else [(name, value)]
            for scalar, x in pairs:
                assert core.set(scalar, x), core.refusal
    assert deck is None or not deck.initialize(0.0)

    def feed(t):
        for name, value in (deck.signals(t).items() if deck is not None else ()):
            flier.set(name, value)

    feed(0.0)
    assert not flier.set_tolerance(tolerance) and not flier.initialize(0.0), flier.problems

    def advance(n):
        for _ in range(n):
            t = flier.sim.t
            if deck is not None:
                deck.step(t, STEP)
            flier.step(t, STEP)
            feed(t + STEP)

    advance(30)
    return flier, advance


@pytest.mark.parametrize("ship", [False, True], ids=["still-ground", "ship-deck"])
def test_standing_pose_as_dop853s_within_the_tolerance(ship):
    poses = {}
    for integrator in ("dop853", "rosenbrock", "auto"):
        flier, advance = ship_flier(integrator, ship)
        advance(20)
        sim = flier.sim
        assert sim.stopped is None and all(c is not None for c in sim.contacts)
        poses[integrator] = np.concatenate([sim.q[:3], sim.q[7:]])
    # both within tolerance 1e-6 of the exact trajectory: their difference is of that order
    assert np.max(np.abs(poses["rosenbrock"] - poses["dop853"])) < 1e-5
    assert np.max(np.abs(poses["auto"] - poses["dop853"])) < 1e-5


@pytest.fixture
def steps_taken(monkeypatch):
    """Counts accepted ROS34PW2 steps by who took them: {"kernel": kernel.cpp's, "python": RosenbrockW's}."""
    from flier_model.integrators import RosenbrockW
    from flier_model.kernel.stepper import KernelRosenbrockW

    taken = {"kernel": 0, "python": 0}
    kernel_step, python_step = KernelRosenbrockW._step_impl, RosenbrockW._step_impl

    def by_kernel(self):
        before = self.native_steps
        result = kernel_step(self)
        taken["kernel"] += self.native_steps - before
        return result

    def by_python(self):
        result = python_step(self)
        taken["python"] += bool(result[0])
        return result

    monkeypatch.setattr(KernelRosenbrockW, "_step_impl", by_kernel)
    monkeypatch.setattr(RosenbrockW, "_step_impl", by_python)
    return taken


@pytest.mark.parametrize("ship", [False, True], ids=["still-ground", "ship-deck"])
def test_the_kernels_rosenbrock_steps_are_the_python_ones(ship, steps_taken):
    """kernel.cpp's ros34pw2_step (Settings.stepper "auto") against RosenbrockW's Python steps
    (its reference, stepper "python") on B2's body at tolerance 1e-6: every step the kernel's,
    the same number of them, and the same state to round-off after 0.5 s (measured: 7e-15 in q,
    6e-14 in v on the deck)."""
    runs = {}
    for stepper in ("python", "auto"):
        steps_taken.update(kernel=0, python=0)
        flier, advance = ship_flier("rosenbrock", ship, stepper=stepper)
        advance(20)
        runs[stepper] = dict(steps_taken), flier.sim.q.copy(), flier.sim.v.copy()
    (python, q_p, v_p), (kernel, q_k, v_k) = runs["python"], runs["auto"]
    assert python["kernel"] == 0 and python["python"] > 0
    assert kernel == {"kernel": python["python"], "python": 0}
    assert np.max(np.abs(q_k - q_p)) < 1e-12 and np.max(np.abs(v_k - v_p)) < 1e-11


def test_the_kernels_rosenbrock_hands_steps_on_the_spheres_to_python(steps_taken):
    """While a compliant sole's spheres touch, W needs their gains (stiffness.sphere_gains, not
    in kernel.cpp): every step from the first touch is RosenbrockW's own, as with stepper "python"
    (placed at the surface, the body's first step is in the air; measured: 1 of 224 steps the kernel's,
    the states 4e-15 apart in q, 6e-13 in v)."""
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import STAND_POSTURE
    from flier_model.objects import ContactObject
    from flier_model.simulator import place_on_object
    from flier_model.soft_contact import SoftContact

    model = paper_humanoid(q_reference=STAND_POSTURE)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    ends = {}
    for stepper in ("python", "auto"):
        steps_taken.update(kernel=0, python=0)
        sim = Simulator(model, obj, q, v, soft=SoftContact.of_model(model), compliant_soles=frozenset({0, 1}),
                        settings=Settings(rtol=1e-6, atol=1e-7, integrator="rosenbrock", stepper=stepper))
        sim.advance(0.05)
        assert len(sim.evaluator.at_state(sim.t, np.concatenate([sim.q, sim.v])).soft.spheres) >= 4
        ends[stepper] = dict(steps_taken), sim.q.copy(), sim.v.copy()
    (python, q_p, v_p), (kernel, q_k, v_k) = ends["python"], ends["auto"]
    assert kernel["python"] >= python["python"] - 1 and kernel["kernel"] <= 1  # the kernel's: before any touch
    assert kernel["kernel"] + kernel["python"] == python["python"]
    assert np.max(np.abs(q_k - q_p)) < 1e-12 and np.max(np.abs(v_k - v_p)) < 1e-10


def test_w_holds_the_fastest_eigenvalue_of_the_standing_body():
    flier, _ = ship_flier("dop853", ship=False)
    sim = flier.sim
    y, t = np.concatenate([sim.q, sim.v]), sim.t
    eps = 1e-7
    rate = sim.evaluator.rate
    J = np.column_stack([(rate(t, y + eps * e) - rate(t, y - eps * e)) / (2 * eps) for e in np.eye(y.size)])
    fastest = np.max(np.abs(np.linalg.eigvals(J)))
    w = ContactPDW(sim.evaluator.at_state(t, y), sim.evaluator.k, sim.evaluator.b)
    assert fastest > 1000  # stiff: DOP853 is bounded to h <= 6.39 / |lambda| < 6.4 ms
    assert abs(np.max(np.abs(np.linalg.eigvals(w.matrix()))) - fastest) < 0.05 * fastest
    assert abs(w.fastest_rate() - fastest) < 0.25 * fastest


def test_auto_takes_rosenbrock_standing_at_1e6_and_dop853_at_the_default_tolerance():
    """B2's body on still ground (one segment: the inputs are held): DOP853 runs at its
    stability bound, "auto" tries ROS34PW2 after AUTO_SPAN and keeps it at tolerance 1e-6
    (its free step about 17 ms, far beyond DOP853's bound of 2.3 ms), and goes back to DOP853
    at 1e-10 (ROS34PW2's free step there about 0.2 ms)."""
    for tolerance, want in ((1e-6, "rosenbrock"), (1e-10, "dop853")):
        flier, advance = ship_flier("auto", ship=False, tolerance=tolerance)
        advance(5)
        assert integrator_kind(flier.sim._run.integrator.solver) == want, tolerance
        assert flier.sim.stiffness.memory["rosenbrock_step"] > 0


@pytest.mark.slow
def test_auto_in_the_paper_drop_at_the_default_tolerance():
    """Table 3's soft gains: in free flight (the joints at rest) ROS34PW2's steps are long and
    "auto" takes it; in contact at tolerance 1e-10 its order-3 steps are short and "auto" goes
    back to DOP853. The touch-down instant stays within 1e-9 s."""
    s, exact = paper_drop()
    sim = Simulator(s.model, s.obj, s.q, s.v, reference=s.reference, settings=Settings(integrator="auto"))
    sim.advance(exact - 0.01)
    assert integrator_kind(sim._run.integrator.solver) == "rosenbrock"
    sim.advance(0.6)
    assert integrator_kind(sim._run.integrator.solver) == "dop853"
    assert abs(sim.impacts[0].t - exact) < 1e-9


@pytest.mark.parametrize("integrator", ["rosenbrock", "auto"])
def test_restored_state_continues_bit_for_bit(integrator):
    s, _ = paper_drop()
    sim = Simulator(s.model, s.obj, s.q, s.v, reference=s.reference, settings=Settings(integrator=integrator,
                                                                                   rtol=1e-6, atol=1e-7))
    sim.advance(0.1)
    state = sim.get_state()
    sim.advance(0.4)  # across the impact and into contact
    first = (sim.t, sim.q.copy(), sim.v.copy(), [e.describe() for e in sim.events])
    sim.set_state(state)
    sim.advance(0.4)
    again = (sim.t, sim.q.copy(), sim.v.copy(), [e.describe() for e in sim.events])
    assert first[0] == again[0] and first[3] == again[3]
    assert np.array_equal(first[1], again[1]) and np.array_equal(first[2], again[2])


def test_unknown_integrator_is_refused_with_the_choices():
    s, _ = paper_drop()
    sim = Simulator(s.model, s.obj, s.q, s.v, reference=s.reference, settings=Settings(integrator="euler"))
    with pytest.raises(ValueError, match="give one of auto, dop853, rosenbrock"):
        sim.advance(0.01)


def resting_on_spheres():
    """The paper humanoid standing in its stand posture on compliant soles (their corner
    spheres carry it), settled for 0.3 s."""
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import STAND_POSTURE
    from flier_model.objects import ContactObject
    from flier_model.simulator import place_on_object
    from flier_model.soft_contact import SoftContact

    model = paper_humanoid(q_reference=STAND_POSTURE)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    sim = Simulator(model, obj, q, v, soft=SoftContact.of_model(model), compliant_soles=frozenset({0, 1}),
                    settings=Settings(rtol=1e-6, atol=1e-7))
    sim.advance(0.3)
    return sim


def test_w_holds_the_spheres_stiffness_of_a_body_resting_on_them():
    sim = resting_on_spheres()
    y, t = np.concatenate([sim.q, sim.v]), sim.t
    assert len(sim.evaluator.at_state(t, y).soft.spheres) >= 4
    eps = 1e-7
    rate = sim.evaluator.rate
    J = np.column_stack([(rate(t, y + eps * e) - rate(t, y - eps * e)) / (2 * eps) for e in np.eye(y.size)])
    want = sorted(np.abs(np.linalg.eigvals(J)), reverse=True)[:4]
    w = sim.stiffness.w(t, y)
    got = sorted(np.abs(np.linalg.eigvals(w.matrix())), reverse=True)[:4]
    assert want[0] > 2e4  # the spheres' damping: far stiffer than the joints' PD
    np.testing.assert_allclose(got, want, rtol=1e-3)
    assert abs(w.fastest_rate() - want[0]) < 0.25 * want[0]
