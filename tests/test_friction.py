"""Coulomb friction at the rigid sole contacts (issue 9) against analytic results.

Every test drives the library's Simulator with friction=Friction(mu_s, mu_k) and compares with
a closed-form result of rigid-body mechanics: the stick/slip threshold of a box on an
accelerating or tilting deck, the sliding acceleration mu_k g, the work of kinetic friction,
the stopping distance and time, Painleve's paradox of a leaning rod, frame invariance and
ZMP = CoP while slipping.
"""
import math
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from flier_model.contact import Character
from flier_model.description import Description, Segment
from flier_model.friction import Friction
from flier_model.model import FlierModel, Sole
from flier_model.models import rigid_box
from flier_model.objects import (
    ContactObject,
    ObjectKinematics,
    PrescribedMotion,
    Wall,
    polynomial_motion,
    rpy_to_matrix,
)
from flier_model.simulator import Settings, Simulator, place_on_object
from flier_model.soft_contact import SoftContact
from flier_model.spatial import GRAVITY as g
from flier_model.zmp import cop, zmp

# The ramping deck: a_x = C t under a box whose friction cone is reached long before it tips
# (b/h = 0.2/0.1 = 2 > mu_s), switched to a constant velocity at T_SWITCH.
C = 2.0                 # m/s^3
MU_S, MU_K = 0.5, 0.4
MASS = 3.0
T_SWITCH = 3.0          # s
T_SLIP = MU_S * g / C   # 2.4525 s


def ramp_box():
    return rigid_box(length=0.4, width=0.4, height=0.2, mass=MASS)


def world_accel(ev) -> np.ndarray:
    """Classical acceleration of the box centre (world): Pinocchio's a is the body-frame
    spatial acceleration, so add w x v before rotating to world."""
    R = pin.Quaternion(ev.q[6], *ev.q[3:6]).toRotationMatrix()
    return R @ (ev.a[:3] + np.cross(ev.v[3:6], ev.v[:3]))


def world_velocity(q, v) -> np.ndarray:
    return pin.Quaternion(q[6], *q[3:6]).toRotationMatrix() @ v[:3]


def analytic_slip_velocity(t):
    """Velocity of the box relative to the deck while it slides (deck x axis):
    integral of (mu_k g - C s) ds from T_SLIP to t."""
    return MU_K * g * (t - T_SLIP) - C / 2 * (t * t - T_SLIP ** 2)


T_RESTICK = T_SWITCH - analytic_slip_velocity(T_SWITCH) / (MU_K * g)  # then it decelerates at mu_k g


def run_ramp(rpy=(0.0, 0.0, 0.0), position=(0.0, 0.0, 0.0), sample_times=()):
    """The ramping deck (yawed and translated by rpy, position), switched at T_SWITCH to a
    constant velocity; returns the simulator and the samples (t, deck-axes relative
    acceleration, zmp, cop, slipping)."""
    box = ramp_box()
    R = rpy_to_matrix(*rpy)
    deck = polynomial_motion(position=position, jerk=R @ np.array([C, 0.0, 0.0]), rpy=rpy)
    obj = ContactObject(deck)
    q, v = place_on_object(box, obj, height=0.0)
    # rtol 1e-12, atol 1e-13: the sliding box's normal gap drifts by the integration's global error,
    # and its Baumgarte term (400 s + 40 s_dot) enters the friction mu_k F_n. At atol 1e-11 the drift
    # is 1e-10 m (8e-8 m/s^2 across, the re-stick 1.4e-9 s late, round-off-dependent: it changes with
    # the Pinocchio release); at 1e-13 it is 3e-13 m (measured: 1e-10 m/s^2 across, 4e-11 along).
    sim = Simulator(box, obj, q, v, friction=Friction(MU_S, MU_K), settings=Settings(rtol=1e-12, atol=1e-13))
    data = box.pin_model.createData()
    samples = []

    def record(ev):
        rel = ev.obj.R.T @ (world_accel(ev) - ev.obj.a)
        samples.append((ev.t, rel, zmp(box, data, ev), cop(ev), ev.contacts[0].slip is not None))

    sim.advance(T_SWITCH, sample_times=[t for t in sample_times if t <= T_SWITCH], on_sample=record)
    k = deck.at(T_SWITCH)
    sim.set_object(ContactObject(polynomial_motion(position=k.p, velocity=k.v, rpy=rpy, t0=T_SWITCH)))
    sim.advance(T_RESTICK + 0.2, sample_times=[t for t in sample_times if t > T_SWITCH], on_sample=record)
    return sim, samples


RAMP_SAMPLES = np.concatenate([np.linspace(0.5, 2.4, 5), np.linspace(2.5, 3.0, 6), [3.05, 3.1, 3.2, 3.3]])


@pytest.fixture(scope="module")
def ramp():
    return run_ramp(sample_times=RAMP_SAMPLES)


def test_box_on_ramping_deck_slips_at_mu_s_g_slides_at_mu_k_g_and_resticks(ramp):
    sim, samples = ramp
    kinds = [e.kind for e in sim.events]
    assert kinds == ["slip", "stick"], [e.describe() for e in sim.events]
    slip, stick = sim.events
    # The slip function mu_s F_n - |F_t| is algebraic in the state and the deck's a(t) = C t;
    # while the box sticks it moves with the deck exactly (constraint drift ~1e-12), and
    # brentq locates the root to 4 eps on the dense output: measured ~1e-12 s.
    assert abs(slip.t - T_SLIP) < 1e-9
    assert slip.detail["direction"][:2] == [-1.0, 0.0]  # the box lags behind the deck
    assert slip.detail["ratio"] == pytest.approx(MU_S, abs=1e-9)
    sliding = [(t, rel) for t, rel, _, _, slipping in samples if T_SLIP < t < T_SWITCH]
    assert len(sliding) == 5 and all(s[4] for s in samples if T_SLIP < s[0] < T_SWITCH)
    for t, rel in sliding:
        expected = MU_K * g - C * t  # friction mu_k g forward, deck a = C t
        # 1e-9 relative: the friction mu_k F_n carries the normal force's Baumgarte term
        # (omega^2 s + 2 zeta omega s_dot with the ~1e-12 m drift the integrator leaves, a few
        # 1e-9 m/s^2 of 3.9); measured <= 5e-10 relative.
        assert abs(rel[0] - expected) < 1e-9 * abs(expected)
        # across and normal: only the Baumgarte term itself, 400 s + 40 s_dot (measured 1.2e-9)
        assert np.max(np.abs(rel[1:])) < 1e-8
    # while sticking (before T_SLIP) and after re-sticking the box moves with the deck
    for t, rel, _, _, slipping in samples:
        if t < T_SLIP or t > T_RESTICK:
            assert not slipping and np.max(np.abs(rel)) < 1e-8
        elif T_SWITCH < t < T_RESTICK:  # the deck no longer accelerates: mu_k g, decelerating the slip
            assert slipping and abs(rel[0] - MU_K * g) < 1e-9 * MU_K * g
    # Re-stick where the relative velocity, analytic_slip_velocity(T_SWITCH) = -0.837 m/s at the
    # switch, has been brought to zero at mu_k g: the stop event (w . d + 1e-12 m/s) is located
    # to 4 eps, its offset delays it by 1e-12 / (mu_k g) = 3e-13 s; measured ~4e-11 s (the
    # velocity integrated through the slip to ~1e-10 relative).
    assert abs(stick.t - T_RESTICK) < 1e-9
    assert sim.contacts[0].slip is None and sim.contacts[0].character == Character.FULL
    k = sim.obj.motion.at(sim.t)
    assert np.linalg.norm(world_velocity(sim.q, sim.v) - k.v) < 1e-9


@pytest.mark.parametrize("a_z", [3.0, -4.0])
def test_vertical_deck_acceleration_scales_the_threshold_to_mu_s_g_plus_a_z(a_z):
    box = ramp_box()
    obj = ContactObject(polynomial_motion(acceleration=(0.0, 0.0, a_z), jerk=(C, 0.0, 0.0)))
    q, v = place_on_object(box, obj, height=0.0)
    sim = Simulator(box, obj, q, v, friction=Friction(MU_S, MU_K))
    t_slip = MU_S * (g + a_z) / C  # normal force m (g + a_z), tangential m C t
    probe = []

    def record(ev):
        probe.append((ev.t, ev.obj.R.T @ (world_accel(ev) - ev.obj.a)))

    sim.advance(t_slip + 0.1, sample_times=[t_slip + 0.05], on_sample=record)
    assert [e.kind for e in sim.events] == ["slip"]
    assert abs(sim.events[0].t - t_slip) < 1e-9  # as in the horizontal case
    t, rel = probe[0]
    expected = MU_K * (g + a_z) - C * t
    assert abs(rel[0] - expected) < 1e-9 * abs(expected)  # the horizontal case's tolerances
    assert abs(rel[2]) < 1e-8


def tilting_deck(theta0: float, omega: float) -> PrescribedMotion:
    """A deck turning about the world x axis through its origin at the constant rate omega:
    R = Rx(theta0 + omega t), w = (omega, 0, 0) exactly, alpha = 0, origin fixed."""
    z = np.zeros(3)
    w = np.array([omega, 0.0, 0.0])
    return PrescribedMotion(lambda t: ObjectKinematics(z, rpy_to_matrix(theta0 + omega * t, 0.0, 0.0), z, w, z, z))


@pytest.mark.parametrize("width, height, mu_s, expected", [
    (0.4, 0.2, 0.5, "slip"),      # b/h = 2 > mu_s: slides at tan(theta) = mu_s
    (0.2, 0.4, 0.8, "to-edge"),   # b/h = 0.5 < mu_s: tips at tan(theta) = b/h
])
def test_box_on_slowly_tilting_deck_slides_at_mu_s_or_tips_at_b_over_h(width, height, mu_s, expected):
    omega = 1e-3  # rad/s
    box = rigid_box(length=0.3, width=width, height=height, mass=2.0)
    b, h = width / 2, height / 2  # half base along the slope (the deck turns about x: slope along y), CoM height
    threshold = min(mu_s, b / h)
    theta0 = math.atan(threshold) - 2e-4  # start just below: 0.2 s to go
    obj = ContactObject(tilting_deck(theta0, omega))
    q, v = place_on_object(box, obj, height=0.0)
    sim = Simulator(box, obj, q, v, friction=Friction(mu_s, 0.8 * mu_s))
    sim.advance(0.25)  # the threshold is reached at 0.2 s
    first = sim.events[0]
    assert first.kind == expected, [e.describe() for e in sim.events]
    theta = theta0 + omega * first.t
    # The quasi-static threshold, to 1e-6 rad: the rotation's only dynamic term on a box at rest
    # on the deck is the centripetal acceleration omega^2 h of its mass centre toward the axis
    # (no Coriolis at rest, alpha = 0, and the box turns about a principal axis at a constant
    # rate, so no torque): it lightens the normal force by m omega^2 h, a relative 1e-8, which
    # moves the threshold by ~1e-8 sin(theta) cos(theta) rad.
    assert abs(theta - math.atan(threshold)) < 1e-6
    # With that term: slip at g sin / (g cos - omega^2 h) = mu_s, tip at
    # g sin h = (g cos - omega^2 h) b; the event is located to ~1e-12 s (1e-15 rad), the
    # state is integrated to rtol 1e-10: 1e-10 rad (measured < 1e-12).
    lever = mu_s if expected == "slip" else b / h
    exact = brentq(lambda th: g * math.sin(th) - lever * (g * math.cos(th) - omega ** 2 * h), 0.0, 1.5)
    assert abs(theta - exact) < 1e-10
    if expected == "slip":
        assert first.detail["direction"][:2] == [0.0, -1.0]  # downhill: gravity in O is -g (0, sin, cos)
    else:
        assert first.detail["edge"] == "right"  # the downhill edge, y_S = -W/2


# -- a box sliding to rest on still ground ----------------------------------------------------
V0 = 1.2
DIRECTION = np.array([0.6, 0.8, 0.0])


def sliding_box():
    box = rigid_box(length=0.4, width=0.3, height=0.2, mass=2.0)
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=0.0)
    v[:3] = V0 * DIRECTION  # body axes = world axes (unrotated)
    return box, obj, q, v


def mechanical_energy(box, q, v):
    data = box.pin_model.createData()
    H = pin.crba(box.pin_model, data, q)
    H = np.triu(H) + np.triu(H, 1).T
    return 0.5 * v @ H @ v + box.total_mass * g * pin.centerOfMass(box.pin_model, data, q)[2]


def test_initial_sliding_velocity_starts_a_slip_at_once():
    """The box starts on the ground with a tangential velocity: its detected (sticking) contact
    is inconsistent with that velocity, so it must slip at once (a "slip" event at t = 0), not
    have the velocity projected away."""
    box, obj, q, v = sliding_box()
    sim = Simulator(box, obj, q, v, friction=Friction(0.5, 0.4))
    sim.advance(0.05)
    slips = [e for e in sim.events if e.kind == "slip"]
    assert slips and slips[0].t == 0.0, [e.describe() for e in sim.events]
    assert np.allclose(slips[0].detail["direction"][:2], DIRECTION[:2], atol=1e-6)
    # still sliding after 0.05 s at V0 - mu_k g t (the stop is at 0.306 s)
    speed = np.linalg.norm(world_velocity(sim.q, sim.v))
    assert speed == pytest.approx(V0 - 0.4 * g * 0.05, rel=1e-9)


def test_sliding_box_loses_mu_k_m_g_d_and_stops_at_v0_squared_over_2_mu_k_g():
    mu_k = 0.4
    box, obj, q, v = sliding_box()
    probe = Simulator(box, obj, q, v)
    # the contact in its slip mode from the start (direction of the relative velocity, no torsion)
    start = replace(probe.contacts[0], slip=(float(DIRECTION[0]), float(DIRECTION[1]), 0.0))
    sim = Simulator(box, obj, q, v, friction=Friction(0.5, mu_k), contacts=[start])
    E0 = mechanical_energy(box, q, v)
    m = box.total_mass
    t_stop = V0 / (mu_k * g)
    d_stop = V0 ** 2 / (2 * mu_k * g)
    samples = []
    sim.advance(t_stop + 0.2, sample_times=np.linspace(0.05, 0.3, 6),
                on_sample=lambda ev: samples.append((ev.t, ev.q.copy(), ev.v.copy())))
    assert [e.kind for e in sim.events] == ["stick"], [e.describe() for e in sim.events]
    for t, qs, vs in samples + [(sim.t, sim.q, sim.v)]:
        d = (qs[:3] - q[:3]) @ DIRECTION
        lost = E0 - mechanical_energy(box, qs, vs)
        # the work of kinetic friction: 1e-8 relative (rtol 1e-10 integration; measured 3e-14)
        assert lost == pytest.approx(mu_k * m * g * d, rel=1e-8)
        assert np.linalg.norm((qs[:3] - q[:3]) - d * DIRECTION) < 1e-12  # straight
        if t < t_stop:
            assert d == pytest.approx(V0 * t - 0.5 * mu_k * g * t * t, rel=1e-9)
    # stops at d = v0^2 / (2 mu_k g) at t = v0 / (mu_k g): the "stick" event (w . d + 1e-12 m/s)
    # located to 4 eps, delayed 1e-12 / (mu_k g) = 2.5e-13 s; measured 3e-13 s
    assert abs(sim.events[0].t - t_stop) < 1e-9
    assert abs((sim.q[:3] - q[:3]) @ DIRECTION - d_stop) < 1e-9
    assert np.max(np.abs(sim.v)) < 1e-9 and sim.contacts[0].slip is None


# -- Painleve's paradox ---------------------------------------------------------------------
ROD = dict(length=1.0, width=0.05, height=0.05, mass=1.0)
ROD_LEAN = 1.0   # rad: the rod's +x end up, its rear bottom edge on the deck
ROD_MU = 2.0
ROD_JERK = 400.0  # m/s^3: the deck is pulled (+x) from under the rod's foot


def leaning_rod(soft: bool):
    """A thin rod leaning at 1 rad on its rear bottom edge, on a deck accelerating toward the
    side of its mass centre (a_x = 400 t). The deck drags the foot forward until the friction
    cone (mu = 2) is reached; the foot then slides backward relative to the deck, away from the
    mass centre, the friction on it pointing toward the mass centre: Painleve's classic case.
    For a planar rod of half length l, I = m l^2 / 3, leaning at theta with its foot sliding
    away from the mass centre, the normal acceleration per unit normal force is
    (1 + 3 cos^2 - 3 mu sin cos) / m, negative for mu = 2 when 0.652 < theta < 1.381."""
    rod = rigid_box(**ROD)
    obj = ContactObject(polynomial_motion(jerk=(ROD_JERK, 0.0, 0.0)))
    q, v = place_on_object(rod, obj, height=0.0, orientation=(0.0, -ROD_LEAN, 0.0))
    sim = Simulator(rod, obj, q, v, friction=Friction(ROD_MU, ROD_MU),
                    soft=SoftContact.of_model(rod) if soft else None)
    assert sim.contacts[0].character == Character.EDGE
    return rod, sim


def rod_normal_compliance(rod, q, p_contact, mu):
    """Analytic J_n H^-1 G_n^T of the sliding edge: the rod (principal axes along its sides,
    turned about y) under the force N (mu, 0, 1) at the edge midpoint P (friction toward +x):
    1/m + (r_x^2 - mu r_x r_z) / I_y, r = P - G, I_y = m (L^2 + H^2) / 12."""
    m = ROD["mass"]
    I_y = m * (ROD["length"] ** 2 + ROD["height"] ** 2) / 12
    r = p_contact - q[:3]
    return 1 / m + (r[0] ** 2 - mu * r[0] * r[2]) / I_y


def test_painleve_without_soft_contact_stops_with_the_reason_and_returns():
    rod, sim = leaning_rod(soft=False)
    start = time.perf_counter()
    sim.advance(0.3)  # must return (a short advance bounds the wall time)
    assert time.perf_counter() - start < 30.0
    assert sim.stopped is not None and "Painleve" in sim.stopped.message
    kinds = [e.kind for e in sim.events]
    assert kinds[0] == "slip" and kinds[-1] == "stop", kinds
    t_event = sim.events[0].t
    assert sim.events[-1].t == t_event and sim.t == pytest.approx(t_event, abs=1e-12)
    # advancing again does nothing: it stays stopped
    sim.advance(0.4)
    assert sim.t == pytest.approx(t_event, abs=1e-12)


def test_painleve_normal_compliance_matches_the_rigid_rod_and_is_negative():
    """At the slip, the library's normal compliance equals the rigid rod's closed form (1e-9
    relative: both are exact linear algebra on the same state) and is negative."""
    rod, sim = leaning_rod(soft=False)
    try:
        sim.advance(0.3)
    except RuntimeError:
        pass  # the stop itself is the previous test's concern
    c = sim.contacts[0]
    assert c.slip is not None and c.slip[0] == pytest.approx(-1.0)
    ev = sim.current()
    a, b = c.edge_corners()
    p = ev.feet[0].p_corners[[a, b]].mean(axis=0)
    library = sim.modes[0].normal_compliance(0, ev)
    analytic = rod_normal_compliance(rod, ev.q, p, ROD_MU)
    assert analytic < 0
    assert library == pytest.approx(analytic, rel=1e-9)
    theta = -pin.rpy.matrixToRpy(pin.Quaternion(ev.q[6], *ev.q[3:6]).toRotationMatrix())[1]
    assert 0.652 < theta < 1.381  # inside the planar paradox range for mu = 2


def test_painleve_with_soft_contact_goes_on_compliant():
    rod, sim = leaning_rod(soft=True)
    start = time.perf_counter()
    sim.advance(0.3)
    assert time.perf_counter() - start < 30.0
    assert sim.stopped is None and sim.t == 0.3
    events = [e for e in sim.events if e.kind == "painleve"]
    assert len(events) == 1, [e.describe() for e in sim.events]
    assert "Painleve" in events[0].detail["reason"] and "compliant" in events[0].detail["resolution"]
    slip = [e for e in sim.events if e.kind == "slip"][0]
    assert events[0].t == slip.t
    assert 0 in sim.compliant and sim.contacts[0] is None
    # the rod goes on resting on its soft corner spheres: not sunk deeper than the scale of the
    # soft law (one sphere carrying the whole weight)
    assert sim.current().soft.penetration < 2 * sim.soft.penetration_scale()


def test_ramping_deck_events_are_frame_invariant(ramp):
    """The same run on a deck yawed by 0.6 rad and translated: every event at the same time
    (1e-9 s, the accuracy of each event) and the same relative motion."""
    sim_ref, samples_ref = ramp
    sim, samples = run_ramp(rpy=(0.0, 0.0, 0.6), position=(1.5, -2.0, 0.3), sample_times=RAMP_SAMPLES)
    assert [e.kind for e in sim.events] == [e.kind for e in sim_ref.events] == ["slip", "stick"]
    for a, b, exact in zip(sim.events, sim_ref.events, (T_SLIP, T_RESTICK)):
        assert abs(a.t - b.t) < 1e-9, (a.kind, a.t - exact, b.t - exact)
    # the relative accelerations to 1e-7 m/s^2: a contact is anchored on the surface
    # (contact.new_contact), and the Baumgarte term omega^2 s then acts on each frame's own
    # integration drift of the normal gap (rtol 1e-10: s ~ 1e-10 m, 20^2 1e-10 = 4e-8 m/s^2)
    for (t, rel, *_), (t_ref, rel_ref, *_) in zip(samples, samples_ref):
        assert t == t_ref and np.max(np.abs(rel - rel_ref)) < 1e-7


def test_zmp_equals_cop_while_sticking_and_slipping(ramp):
    """Only the rigid sole carries the box, so the multibody ZMP and the CoP of the reactions
    coincide (1e-9 m: the same wrench computed two ways, round-off ~1e-15 m), while it sticks
    and while it slips (the friction folded into the normal row moves the CoP forward)."""
    _, samples = ramp
    modes = set()
    for t, _, p_zmp, p_cop, slipping in samples:
        assert np.all(np.isfinite(p_zmp))
        assert np.linalg.norm(p_zmp - p_cop) < 1e-9, (t, p_zmp, p_cop)
        modes.add(slipping)
    assert modes == {True, False}


# -- through an FMU ----------------------------------------------------------------------------

@pytest.mark.parametrize("model", [0, 1])
def test_fmu_friction_model_decides_whether_a_box_slides_on_an_accelerating_deck(model, tmp_path):
    """A box URDF FMU resting on a deck accelerating at 2 m/s^2 with mu_s = 0.1 (the cone holds
    only up to 0.98 m/s^2): with friction.model = 1 its sole slips, relative to the deck at
    (a - mu_k g) t; with 0 (no slip) it is carried along and never slips."""

    from test_fmu import Slave
    from test_restitution import build_box_fmu
    box = build_box_fmu(tmp_path, 0.0)
    a, mu_s, mu_k, h = 2.0, 0.1, 0.08, 0.01
    coefficients = {"friction.static": mu_s, "friction.kinetic": mu_k} if model else {}  # refused with model 0
    s = Slave(box).setup(**{"friction.model": model, **coefficients, "platform.ax": a}).start()
    for k in range(20):  # the deck's motion x = a t^2 / 2, as a platform FMU would give it
        t = k * h
        s.set("platform.x", a * t * t / 2)
        s.set("platform.vx", a * t)
        s.step(h)
    t = 20 * h
    if model:
        assert s.get("bottom.slip") == 1
        # the box's own acceleration is mu_k g, the deck's a: the slip speed is (a - mu_k g) t
        assert s.get("bottom.slip_speed") == pytest.approx((a - mu_k * g) * t, rel=1e-6)
    else:
        assert s.get("bottom.slip") == 0 and s.get("bottom.slip_speed") == 0.0
        assert s.get("com.vx") == pytest.approx(a * t, rel=1e-6)  # carried with the deck
    s.close()


# -- a ladder against a wall ------------------------------------------------------------------
LADDER = dict(length=3.0, width=0.4, height=0.04, mass=10.0)


def leaning_ladder(alpha: float, mu_s: float):
    """A uniform ladder (a thin box, 3 m long) at alpha to the floor, its rear bottom edge on the
    floor (rigid EDGE contact with friction) and its top end's spheres pressed into a
    frictionless wall (soft contact, objects.Wall) by their static penetration: it starts in
    equilibrium whenever the floor's friction can hold the wall's push. Returns the simulator
    and mu_c, the friction the statics of this very geometry need: about the floor edge A,
    W (x_G - x_A) = N_w z_B (N_w horizontal at the spheres' contact height z_B), and the floor
    must give the horizontal N_w = mu_c W."""
    L, w, h = LADDER["length"], LADDER["width"], LADDER["height"]
    foot = 0.04  # the rigid sole: the bottom face's last 4 cm (the rest of the ladder is soft spheres)
    ladder = FlierModel.from_description(
        Description("ladder", [Segment("ladder", LADDER["mass"], "box", (L, w, h), (0, 0, 0))]),
        soles=[Sole("foot", "ladder", (-(L - foot) / 2, 0, -h / 2), foot, w)])
    ground = ContactObject.ground()
    q, v = place_on_object(ladder, ground, orientation=(0.0, -alpha, 0.0))
    soft = SoftContact.of_model(ladder, radius=0.01)
    data = ladder.pin_model.createData()
    pin.forwardKinematics(ladder.pin_model, data, q)
    centres = np.where((soft.sole_of < 0)[:, None], soft.sphere_centers(data), -np.inf)  # the body's spheres
    top = np.nonzero(centres[:, 0] > centres[:, 0].max() - 1e-9)[0]  # the two nearest the wall
    assert len(top) == 2
    x_A = data.oMi[1].act(np.array([-L / 2, 0.0, -h / 2]))[0]  # the rear bottom edge
    x_G, z_B = q[0], centres[top[0], 2]
    weight = LADDER["mass"] * g
    mu_c = (x_G - x_A) / z_B
    depth = soft.law.static_penetration(mu_c * weight / 2)  # two spheres share N_w
    wall = Wall(point=(centres[top[0], 0] + soft.radius[top[0]] - depth, 0.0, 0.0), normal=(-1.0, 0.0, 0.0),
                friction=0.0)
    obj = ContactObject(ground.motion, walls=(wall,))
    sim = Simulator(ladder, obj, q, v, friction=Friction(mu_s, 0.8 * mu_s), soft=soft)
    assert sim.contacts[0].character == Character.EDGE
    return sim, mu_c


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [1.0, 1.2])
def test_ladder_against_a_frictionless_wall_slips_when_tan_alpha_is_below_one_over_2_mu(alpha):
    """The classic ladder: with friction mu at the floor only it slips when
    tan(alpha) < 1 / (2 mu) (a line ladder). For this ladder, h = 4 cm thick with spheres of
    r = 1 cm at the wall, the same statics about the floor edge give
    mu_c = (L/2 cos - h/2 sin) / ((L - r) sin + r cos), which tends to 1 / (2 tan alpha) as h, r -> 0.
    The test takes mu 1e-6 relative above and below mu_c: the rigid floor contact and the wall's
    spheres at their static penetration are in equilibrium to round-off, so the reactions are
    the statics' to ~1e-12 relative and the cone test decides at 1e-6."""
    _, mu_c = leaning_ladder(alpha, 1.0)
    L, h, r = LADDER["length"], LADDER["height"], 0.01
    c, s = math.cos(alpha), math.sin(alpha)
    assert mu_c == pytest.approx((L / 2 * c - h / 2 * s) / ((L - r) * s + r * c), rel=1e-12)
    holding, _ = leaning_ladder(alpha, mu_c * (1 + 1e-6))
    holding.advance(0.3)
    assert [e.kind for e in holding.events] == [], [e.describe() for e in holding.events]
    assert np.max(np.abs(holding.v)) < 1e-9  # still at rest
    slipping, _ = leaning_ladder(alpha, mu_c * (1 - 1e-6))
    q0 = slipping.q.copy()
    slipping.advance(0.3)
    first = slipping.events[0]
    assert (first.kind, first.t) == ("slip", 0.0), [e.describe() for e in slipping.events]
    assert first.detail["direction"][0] == pytest.approx(-1.0)  # the foot slides away from the wall
    assert slipping.q[0] < q0[0] - 1e-3  # and the ladder slides down the wall
    assert slipping.q[2] < q0[2] - 1e-3


@pytest.mark.parametrize("kw, says", [({"normal": (1.0, 1.0, 0.0)}, "unit 3-vector"),
                                      ({"normal": (float("nan"), 0.0, 1.0)}, "unit 3-vector"),
                                      ({"normal": (1.0, 0.0, 0.0), "friction": -0.1}, "friction must be >= 0")])
def test_a_bad_wall_is_refused_with_what_is_wrong(kw, says):
    with pytest.raises(ValueError, match=says):
        Wall(point=(0.0, 0.0, 0.0), **kw)


def test_sticking_soles_absorb_the_holds_velocity_jump_at_each_communication_point(fmus):
    """The heave case with a surge added (5 cm, 2 s: 0.5 m/s^2 at most, far inside mu_s g), with
    friction, at 10 ms steps through the master: at every communication point the new
    second-order hold's velocity differs from the old one's by its O(h^2) error (up to 8e-5 m/s
    along the deck), which friction gives within the step; the soles must stick through it, not
    log a slip and a re-stick at every point (without the absorption: 2 per step)."""
    from co_sim.master import load_case, run_case

    case = load_case("co_sim/cases/heave.toml")
    deck = next(spec for spec in case["fmu"] if spec["name"] == "deck")
    deck["parameters"] |= {"x.amplitude": 0.05, "x.period": 2.0}
    flier = next(spec for spec in case["fmu"] if spec["name"] == "flier")
    flier["parameters"]["friction.model"] = 1
    case["step"], case["stop_time"] = 0.01, 1.0
    result = run_case(case, progress=False)
    assert result.completed, result.message
    col = result.columns.index("flier.events")
    assert result.rows[-1][col] == 0, "the sticking soles logged events on a gently heaving deck"
