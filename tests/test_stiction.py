"""Karnopp's stiction band (friction.STICTION_SPEED) against closed-form results of a box on a
still deck tilted at theta, started sliding downhill at 0.5 mm/s (below the band's 1 mm/s).

Coulomb's law alone lets such a slip creep: on a slope between mu_k and mu_s it accelerates
at g (sin - mu_k cos) from 0.5 mm/s, though static friction could hold the box. In the band the
slip sticks at a settle where static friction holds it (the modes solved with the dynamics, the
creeping contact at rest), slides on as Coulomb's where it cannot; a slip its deceleration stops
within STOP_HORIZON is left to its exact "stick" event.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from flier_model import friction
from flier_model.friction import Friction
from flier_model.models import rigid_box
from flier_model.objects import ContactObject, polynomial_motion
from flier_model.simulator import Settings, Simulator, place_on_object
from flier_model.spatial import GRAVITY as g

MU_S, MU_K = 0.5, 0.4
CREEP = 5e-4  # m/s: half the stiction band


def creeping_box(slope: float, speed: float = CREEP):
    """The box on a deck rolled so that tan(theta) = slope (downhill: the deck's -y), sliding
    downhill at `speed` in its slip mode from the start."""
    theta = math.atan(slope)
    box = rigid_box(length=0.4, width=0.3, height=0.2, mass=2.0)
    obj = ContactObject(polynomial_motion(rpy=(theta, 0.0, 0.0)))
    q, v = place_on_object(box, obj, height=0.0)
    v[1] = -speed  # body axes = deck axes
    probe = Simulator(box, obj, q, v)
    start = replace(probe.contacts[0], slip=(0.0, -1.0, 0.0))
    sim = Simulator(box, obj, q, v, friction=Friction(MU_S, MU_K), contacts=[start],
                    settings=Settings(rtol=1e-12, atol=1e-13))
    return theta, sim, q


def downhill_travel(sim, q0, theta) -> float:
    """How far the box's centre has moved down the slope (m)."""
    return float(-(sim.q[:3] - q0[:3]) @ np.array([0.0, math.cos(theta), math.sin(theta)]))


@pytest.mark.parametrize("slope", [MU_K, 0.45])
def test_a_creeping_slip_on_a_slope_static_friction_holds_sticks_at_once(slope):
    theta, sim, q0 = creeping_box(slope)
    sim.advance(0.2)
    kinds = [(e.kind, e.t) for e in sim.events]
    assert kinds == [("stick", 0.0)], [e.describe() for e in sim.events]
    assert sim.events[0].detail["speed"] == pytest.approx(CREEP, rel=1e-9)
    assert sim.contacts[0].slip is None
    ev = sim.current()
    r = ev.reactions[0]
    # held: the tangential reaction carries the weight's slope component, tan(theta) of the normal
    assert np.hypot(*r.F[:2]) / r.F[2] == pytest.approx(slope, rel=1e-9)
    assert np.max(np.abs(sim.v)) < 1e-9
    # it stopped where it was: the creep's 0.5 mm/s is taken by the stop, no travel after it
    assert abs(downhill_travel(sim, q0, theta)) < 1e-9


def test_a_creeping_slip_static_friction_cannot_hold_slides_on_as_coulombs():
    slope = 0.55  # > mu_s: the slip stays a slip, accelerating from 0.5 mm/s at g (sin - mu_k cos)
    theta, sim, q0 = creeping_box(slope)
    t_end = 0.2
    sim.advance(t_end)
    assert sim.events == [] and sim.contacts[0].slip is not None, [e.describe() for e in sim.events]
    a = g * (math.sin(theta) - MU_K * math.cos(theta))
    assert downhill_travel(sim, q0, theta) == pytest.approx(CREEP * t_end + 0.5 * a * t_end ** 2, rel=1e-8)


def test_a_creeping_slip_its_deceleration_stops_soon_keeps_its_exact_stop_event():
    theta, sim, q0 = creeping_box(0.0)  # flat: decelerates at mu_k g, stops in 0.13 ms < STOP_HORIZON
    t_stop = CREEP / (MU_K * g)
    assert t_stop < friction.STOP_HORIZON
    sim.advance(0.05)
    assert [e.kind for e in sim.events] == ["stick"], [e.describe() for e in sim.events]
    assert abs(sim.events[0].t - t_stop) < 1e-9  # the "stick" event, located as without the band
    assert "reason" not in sim.events[0].detail
    assert downhill_travel(sim, q0, theta) == pytest.approx(CREEP ** 2 / (2 * MU_K * g), rel=1e-6)


def test_a_slip_that_slows_into_the_band_stops_at_the_next_communication_point_not_at_its_end():
    """Just under mu_k the downhill slip decelerates at g (mu_k cos - sin) = 0.091 m/s^2: from
    2 mm/s it would stop at 21.9 ms. New inputs every 5 ms (the deck's acceleration across the
    slope switched by 1e-6 m/s^2, its pose and twist continuous, so the running integration would
    go on across them) restart it at 15 ms, the first point in the band (0.63 mm/s, 6.9 ms from
    its stop): it sticks there."""
    slope, start_speed, window = 0.39, 2e-3, 0.005
    theta, sim, q0 = creeping_box(slope, start_speed)
    deceleration = g * (MU_K * math.cos(theta) - math.sin(theta))
    t = 0.0
    for k in range(8):
        kin = sim.obj.motion.at(t)
        motion = polynomial_motion(position=kin.p, velocity=kin.v, acceleration=(1e-6 * (-1) ** k, 0.0, 0.0),
                                   rpy=(theta, 0.0, 0.0), t0=t)
        sim.set_inputs(ContactObject(motion), sim.reference, t + window)
        t += window
        sim.advance(t)
    stops = [e for e in sim.events if e.kind == "stick"]
    assert [e.t for e in stops] == [pytest.approx(0.015, abs=1e-12)], [e.describe() for e in sim.events]
    assert stops[0].detail["speed"] == pytest.approx(start_speed - deceleration * 0.015, rel=1e-6)
    assert start_speed / deceleration > 0.02  # Coulomb's own stop, the "stick" event, would be later
    assert sim.contacts[0].slip is None and np.max(np.abs(sim.v)) < 1e-9
