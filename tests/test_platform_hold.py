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


def deck_flier(order: int):
    """B2's body (the ship case's parameters) on ShipDeck's core with `platform.hold` = order,
    initialised at t = 0 at tolerance 1e-6; returns (flier, deck, step n windows)."""
    specs = {Path(f["path"]).stem: f for f in tomllib.loads(SHIP_CASE.read_text())["fmu"]}
    flier = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), settings=Settings())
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
