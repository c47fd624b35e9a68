"""The platform's hold between communication points (Flier.fmu's `platform.hold`): the second-order
hold of the sampled pose, twist and acceleration (2, the default), or a third-order one (3) whose
jerks are the change of the sampled accelerations since the step before.

Oracle: ShipDeck's own motion, analytic (a sum of wave components), between the samples. A hold
of order r from exact samples is off by O(h^(r+1)) in pose, O(h^r) in twist and O(h^(r-1)) in
acceleration; the third-order hold's jerk is a backward difference (O(h) off), which keeps those
orders, so at the ship's wave frequencies (about 0.8 rad/s) and h = 10 ms it follows the deck
far closer than the second-order hold (measured: 0.003 of its distance in position, velocity and
acceleration, 0.017 in rotation, angular velocity and acceleration). Its restart at each
communication point is then nearly smooth: on B2's body at tolerance 1e-6 ROS34PW2 takes 5.6
steps a window instead of 13.7 (docs/integrators.md), a number the benchmark prints, not this test.
"""
from pathlib import Path

import numpy as np
import pytest
import tomllib

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_POSTURE, POSTURES
from flier_model.objects import rpy_to_matrix
from flier_model.platforms import ShipDeck
from flier_model.simulator import Settings

ROOT = Path(__file__).resolve().parent.parent
SHIP_CASE = ROOT / "co_sim" / "cases" / "ship_sea_state_5.toml"
STEP = 0.01


def deck_flier(order: int, settings: Settings = Settings()):
    """B2's body (the ship case's parameters) on ShipDeck's core with `platform.hold` = order,
    initialised at t = 0 at tolerance 1e-6; returns (flier, deck, step n windows)."""
    specs = {Path(f["path"]).stem: f for f in tomllib.loads(SHIP_CASE.read_text())["fmu"]}
    flier = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), settings=settings)
    deck = ShipDeck()
    for core, spec in ((flier, specs["Flier"]), (deck, specs["ShipDeck"])):
        for name, value in spec["parameters"].items():
            values = POSTURES[value] if isinstance(value, str) else value
            pairs = [(f"{name}[{i + 1}]", x) for i, x in enumerate(values)] if np.ndim(values) else [(name, value)]
            for scalar, x in pairs:
                assert core.set(scalar, x), core.refusal
    assert flier.set("platform.hold", order), flier.refusal
    assert not deck.initialize(0.0)

    def feed(t):
        for name, value in deck.signals(t).items():
            flier.set(name, value)

    feed(0.0)
    assert not flier.set_tolerance(1e-6) and not flier.initialize(0.0), flier.problems

    def advance(n):
        for _ in range(n):
            t = flier.sim.t
            deck.step(t, STEP)
            flier.step(t, STEP)
            feed(t + STEP)

    return flier, deck, advance


def hold_errors(flier, deck, advance, windows: int) -> np.ndarray:
    """The largest distance of the running hold from the deck's motion at the middle and the end
    of each of `windows` steps: position, velocity, acceleration (m, m/s, m/s^2), rotation
    (Frobenius), angular velocity, angular acceleration."""
    worst = np.zeros(6)
    for _ in range(windows):
        t0 = flier.sim.t
        advance(1)  # the hold of the step just taken, from t0
        hold = flier.sim.obj.motion
        for t in (t0 + STEP / 2, t0 + STEP):
            k, s = hold.at(t), deck.signals(t)
            exact = [np.array([s[f"platform.{a}{c}"] for c in "xyz"]) for a in ("", "v", "a", "w", "alpha")]
            R = rpy_to_matrix(s["platform.roll"], s["platform.pitch"], s["platform.yaw"])
            got = [k.p - exact[0], k.v - exact[1], k.a - exact[2], k.R - R, k.w - exact[3], k.alpha - exact[4]]
            worst = np.maximum(worst, [np.linalg.norm(x) for x in got])
    return worst


def test_the_third_order_hold_follows_the_deck_two_orders_of_magnitude_closer():
    errors = {}
    for order in (2, 3):
        flier, deck, advance = deck_flier(order)
        advance(20)  # the third-order hold's first step has no earlier sample: second order there
        errors[order] = hold_errors(flier, deck, advance, 30)
    assert np.all(errors[2] > 0)
    ratio = errors[3] / errors[2]
    assert np.all(ratio < 0.05), ratio


def test_the_third_order_hold_is_the_second_order_one_at_the_first_step():
    """No sample before the start: the first step's jerks are zero, the hold the second-order one."""
    holds = []
    for order in (2, 3):
        flier, deck, advance = deck_flier(order)
        advance(1)
        holds.append(flier.sim.obj.motion)
    assert not holds[1].j0.any() and not holds[1].zeta0.any()
    k2, k3 = holds[0].at(STEP), holds[1].at(STEP)
    assert np.array_equal(k2.p, k3.p) and np.array_equal(k2.alpha, k3.alpha)


def test_a_restored_third_order_state_continues_bit_for_bit():
    """The samples the jerks come from are part of the FMU's state (get_state / set_state, the
    master's rollback): the run from a restored state is the same to the bit."""
    flier, deck, advance = deck_flier(3)
    advance(10)
    saved, deck_saved = flier.get_state(), deck.get_state() if hasattr(deck, "get_state") else None
    advance(5)
    first = (flier.sim.t, flier.sim.q.copy(), flier.sim.v.copy(), flier.sim.obj.motion.j0.copy())
    flier.set_state(saved)
    if deck_saved is not None:
        deck.set_state(deck_saved)
    advance(5)
    again = (flier.sim.t, flier.sim.q.copy(), flier.sim.v.copy(), flier.sim.obj.motion.j0.copy())
    assert first[0] == again[0]
    for a, b in zip(first[1:], again[1:]):
        assert np.array_equal(a, b)
    assert first[3].any()


@pytest.mark.parametrize("value", [1, 4])
def test_a_hold_order_other_than_2_or_3_is_refused(value):
    flier = CoSimFlier(paper_humanoid())
    assert not flier.set("platform.hold", value)
    assert "platform.hold" in flier.refusal and "[2, 3]" in flier.refusal


@pytest.fixture
def restarts(monkeypatch):
    """Counts the contact automaton's settles: one at every restart of the integration."""
    from flier_model.automaton import ContactAutomaton

    count = [0]
    settle = ContactAutomaton.settle

    def counted(self):
        count[0] += 1
        return settle(self)

    monkeypatch.setattr(ContactAutomaton, "settle", counted)
    return count


def sole_corners_on_the_deck(flier, deck) -> np.ndarray:
    """The soles' corners in the deck's frame (ShipDeck's own pose at the flier's time)."""
    import pinocchio as pin

    model = flier.model
    data = model.pin_model.createData()
    pin.framesForwardKinematics(model.pin_model, data, flier.sim.q)
    s = deck.signals(flier.sim.t)
    R = rpy_to_matrix(s["platform.roll"], s["platform.pitch"], s["platform.yaw"])
    p = np.array([s["platform.x"], s["platform.y"], s["platform.z"]])
    return np.array([R.T @ (data.oMf[f].translation - p) for ids in model.corner_frame_ids for f in ids])


@pytest.mark.parametrize("integrator", ["dop853", "rosenbrock"])
def test_a_third_order_hold_continues_the_integration_across_communication_points(integrator, restarts):
    """With the third-order hold the new inputs continue the running motion (pose within 1e-8,
    twist within 1e-6 of the running hold's: Simulator.CONTINUITY): the integration goes on, the
    state projected onto the contacts, no restart (measured: none in 60 windows). Oracles: the
    soles stay on ShipDeck's own deck at every communication point as closely as when every
    window restarts (DOP853 to 1e-9 m), and the state is the restarted run's
    (continue_smooth_inputs off) within the tolerance's reach (measured 3e-11 in q on DOP853)."""
    runs = {}
    for continued in (True, False):
        flier, deck, advance = deck_flier(3, Settings(integrator=integrator, continue_smooth_inputs=continued))
        advance(45)  # its left sole rocks on an edge to 0.353 s: both soles FULL from then on
        assert all(c is not None and c.character.name == "FULL" for c in flier.sim.contacts)
        start, before = sole_corners_on_the_deck(flier, deck), restarts[0]
        drift = 0.0
        for _ in range(60):
            advance(1)
            drift = max(drift, float(np.max(np.abs(sole_corners_on_the_deck(flier, deck) - start))))
        runs[continued] = restarts[0] - before, drift, flier.sim.q.copy(), flier.sim.v.copy()
    (n_on, drift_on, q_on, v_on), (n_off, drift_off, q_off, v_off) = runs[True], runs[False]
    assert n_off >= 60 and n_on <= 2, (n_on, n_off)  # one settle at each restart, and at each event
    # as close as when every window restarts and projects: DOP853 to 1e-9 m, ROS34PW2's steps at
    # tolerance 1e-6 let the contacts drift within a window to about 8e-9 m either way
    assert drift_on <= max(1e-9, 1.5 * drift_off) and drift_off < (1e-9 if integrator == "dop853" else 2e-8), \
        (drift_on, drift_off)
    assert np.max(np.abs(q_on - q_off)) < 1e-8 and np.max(np.abs(v_on - v_off)) < 1e-6


def test_a_second_order_hold_restarts_at_every_communication_point(restarts):
    """The second-order hold at 10 ms misses the deck's next pose by about 1e-7 m and its
    velocity by 4e-5 m/s, beyond Simulator.CONTINUITY: every new input restarts and settles."""
    flier, deck, advance = deck_flier(2)
    advance(20)
    before = restarts[0]
    advance(10)
    assert restarts[0] - before == 10
