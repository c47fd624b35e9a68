"""Soft (Hunt-Crossley) contact (issue 9) against the force law's analytic results.

A box whose sole is compliant rests on its four corner spheres at the static solution of the
law, a box hitting a free-falling deck rebounds with the law's coefficient of restitution, and
the paper's humanoid falling from its drop height comes to rest lying on the ground, every
body part held by its spheres.
"""
import math
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from flier_model.friction import Friction
from flier_model.models import paper_humanoid, rigid_box
from flier_model.models.paper_humanoid import DEMO_POSTURE
from flier_model.objects import ContactObject, polynomial_motion
from flier_model.results import run_and_record
from flier_model.simulator import Simulator, place_on_object
from flier_model.soft_contact import SoftContact, SoftContactLaw
from flier_model.spatial import GRAVITY as g
from flier_model.zmp import total_reaction

BOX = dict(length=0.3, width=0.2, height=0.1, mass=2.0)
SOLE = frozenset({0})


@pytest.mark.parametrize("law", [
    SoftContactLaw(dissipation=20.0),                                # Hertz, p = 1.5
    SoftContactLaw(stiffness=2.0e5, exponent=1.0, dissipation=20.0),  # linear spring
], ids=["hertz", "linear"])
def test_box_rests_on_its_corner_spheres_at_the_static_penetration(law):
    """Each corner sphere carries m g / 4 at rest: delta = (m g / (4 k))^(1/p). The
    dissipation alpha = 20 s/m (damping alpha k delta^p, a damping ratio ~0.3 for the
    vertical and rocking modes of this box) lets it settle in ~0.3 s; the static solution
    does not depend on alpha."""
    box = rigid_box(**BOX)
    soft = SoftContact.of_model(box, law)
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=0.0)
    sim = Simulator(box, obj, q, v, soft=soft, compliant_soles=SOLE)
    assert sim.contacts == [None]  # the compliant sole has no rigid contact
    sim.advance(0.8)
    ev = sim.current()
    m = box.total_mass
    delta = (m * g / (4 * law.stiffness)) ** (1 / law.exponent)
    assert law.static_penetration(m * g / 4) == pytest.approx(delta, rel=1e-14)
    # four touching points, the sole's corners, each delta deep: 1e-9 m (the oscillation has
    # decayed by exp(-0.8 zeta omega) ~ 1e-30 of its 1e-4 m amplitude; what is left is the
    # integrator's noise, measured ~1e-12 m)
    assert ev.soft.points.shape == (4, 3)
    assert np.max(np.abs(ev.soft.points[:, 2] + delta)) < 1e-9
    assert abs(ev.soft.penetration - delta) < 1e-9
    assert abs(ev.q[2] - (BOX["height"] / 2 - delta)) < 1e-9  # the box centre from the positions
    # each sphere carries a quarter of the weight, straight up (no slip: no friction)
    assert np.max(np.abs(ev.soft.forces[:, 2] - m * g / 4)) < 1e-6 * m * g
    assert np.max(np.abs(ev.soft.forces[:, :2])) < 1e-6 * m * g
    assert np.max(np.abs(ev.v)) < 1e-8


def analytic_restitution(alpha: float, v_in: float) -> float:
    """e = v_out / v_in from m v dv/d delta = -k delta^p (1 + alpha v): integrating in and out,
    alpha v_in - ln(1 + alpha v_in) = -alpha v_out - ln(1 - alpha v_out) (independent of m, k, p)."""
    x = alpha * v_in
    y = brentq(lambda y: x - math.log1p(x) + y + math.log1p(-y), 0.0, 1.0 - 1e-15, xtol=1e-16, rtol=1e-15)
    return y / x


@pytest.mark.parametrize("v_in", [1.0, 0.3])
def test_drop_on_free_falling_deck_rebounds_with_the_laws_restitution(v_in):
    """The deck free-falls with the box, so gravity plays no part in their relative motion: the
    box approaches at v_in, its four corner spheres hit at once (each carrying a quarter of the
    mass, which drops out of e), and it leaves at v_out = e v_in."""
    law = SoftContactLaw()  # alpha = 1 s/m
    box = rigid_box(**BOX)
    soft = SoftContact.of_model(box, law)
    obj = ContactObject(polynomial_motion(acceleration=(0.0, 0.0, -g)))
    gap = 1e-3
    q, v = place_on_object(box, obj, height=gap)
    v[2] -= v_in  # relative approach velocity (body axes = world axes)
    sim = Simulator(box, obj, q, v, soft=soft, compliant_soles=SOLE)
    t_end = gap / v_in + 0.05  # the contact lasts ~10 ms
    samples = []
    sim.advance(t_end, sample_times=np.linspace(0.001, t_end, 200),
                on_sample=lambda ev: samples.append((ev.t, ev.soft.penetration, ev.v[2] - ev.obj.v[2],
                                                     ev.q.copy())))
    touching = [i for i, s in enumerate(samples) if s[1] > 0]
    assert touching and touching[-1] < len(samples) - 10
    after = samples[touching[-1] + 1:]
    v_out = np.array([s[2] for s in after])
    assert np.all(v_out > 0) and np.ptp(v_out) < 1e-12  # free again: constant relative velocity
    for s in after:
        assert np.max(np.abs(s[3][3:7] - q[3:7])) < 1e-12  # flat: the spheres hit and leave together
    e = analytic_restitution(law.dissipation, v_in)
    assert law.restitution(v_in) == pytest.approx(e, rel=1e-12)
    # 1e-6 relative: the force k delta^p starts and ends with a delta^1.5 kink that is not an
    # event (the soft contact has none), so the integrator steps across touch-down and
    # separation with steps straddling them, which its error estimate underrates; measured
    # 1e-9 (v_in = 1) and 3e-7 (v_in = 0.3) at rtol 1e-10.
    assert v_out[0] / v_in == pytest.approx(e, rel=1e-6)


def test_a_compliant_sole_reports_its_contact_force_and_slip():
    """A box on its compliant sole, launched at 1 m/s along x: its outputs say FULL contact
    (four corner spheres), slipping while its speed is above the law's v_s = 0.01 m/s, with the
    friction force mu F_n (regularised: mu u / sqrt(u^2 + v_s^2), 5e-5 below mu at 1 m/s) and
    the speed of the box (it barely pitches: 1e-3); at rest the normal force is the weight.
    (Dissipation 20 s/m, as above: with the default 1 s/m the 2 kg box rattles on its spheres
    at 50 Hz for seconds.)"""
    box = rigid_box(**BOX)
    soft = SoftContact.of_model(box, SoftContactLaw(dissipation=20.0))
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=0.0)
    v[0] = 1.0
    sim = Simulator(box, obj, q, v, soft=soft, compliant_soles=SOLE)
    rows = run_and_record(sim, 0.5, dt=0.01, progress=False).rows
    mu = soft.law.friction
    sliding = [r for r in rows if 0.02 <= r["t"] <= 0.1]  # settled into the surface, still fast
    for r in sliding:
        assert (r["bottom.contact"], r["bottom.m"], r["bottom.slip"]) == (1, 6, 1), r["t"]
        assert r["bottom.slip_speed"] == pytest.approx(r["base.vx"], rel=1e-3)
        assert r["bottom.fx"] / r["bottom.fz"] == pytest.approx(-mu, rel=1e-3)
    at_rest = rows[-1]
    assert (at_rest["bottom.contact"], at_rest["bottom.slip"]) == (1, 0)
    assert at_rest["bottom.slip_speed"] < 1e-6
    assert at_rest["bottom.fz"] == pytest.approx(BOX["mass"] * g, rel=1e-6)
    # the box slid about v0^2 / (2 mu g) = 8.5 cm (a little more: the friction fades below v_s)
    assert 0.085 < at_rest["base.x"] - q[0] < 0.09


def test_soft_contact_is_frame_invariant():
    """The compliant box launched at 1 m/s, on still ground and on a deck yawed by 0.6 rad,
    translated and moving uniformly at (0.3, -0.2, 0) m/s with the same relative start: the same
    motion relative to the deck (1e-9 m over 0.3 s of sliding to rest; soft contact has no events
    whose times could differ, so the states are compared)."""
    box = rigid_box(**BOX)
    law = SoftContactLaw(dissipation=20.0)

    def relative_path(motion):
        obj = ContactObject(motion)
        q, v = place_on_object(box, obj, height=0.0)
        R = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
        k = obj.motion.at(0.0)
        v[:3] += R.T @ (k.R @ np.array([1.0, 0.0, 0.0]))  # 1 m/s along the deck's x, relative
        sim = Simulator(box, obj, q, v, soft=SoftContact.of_model(box, law), compliant_soles=SOLE)
        out = []
        sim.advance(0.3, sample_times=np.linspace(0.03, 0.3, 10),
                    on_sample=lambda ev: out.append(ev.obj.to_object(ev.q[:3])))
        return np.array(out)

    still = relative_path(ContactObject.ground().motion)
    moving = relative_path(polynomial_motion(position=(1.5, -2.0, 0.3), velocity=(0.3, -0.2, 0.0),
                                             rpy=(0.0, 0.0, 0.6)))
    assert still[-1][0] > 0.08  # it slid
    assert np.max(np.abs(moving - still)) < 1e-9


class Crawl:
    """A stop function that never stops the run but fails it, instead of letting it hang, when
    the integration crawls (1000 accepted steps advancing less than 1e-5 s) or the wall time
    exceeds a budget. It is called at every accepted step (and inside root finding)."""

    def __init__(self, budget: float):
        self.start = time.perf_counter()
        self.budget = budget
        self.mark, self.calls = -1.0, 0

    def __call__(self, ev) -> float:
        self.calls += 1
        if ev.t > self.mark + 1e-5:
            self.mark, self.calls = ev.t, 0
        if self.calls > 1000:
            raise AssertionError(f"the integration crawls at t = {ev.t:.9f} s (1000 steps within 1e-5 s); "
                                 f"contacts {[(c.character.name, c.slip) if c else None for c in ev.contacts]}")
        if time.perf_counter() - self.start > self.budget:
            raise AssertionError(f"wall time budget {self.budget} s exceeded at t = {ev.t:.6f} s")
        return 1.0


@pytest.mark.slow
def test_humanoid_fall_ends_lying_at_rest_on_its_spheres():
    """The paper's humanoid in its demonstration posture dropped 0.1034 m with friction at the
    soles and soft contact on every body part: it falls over and comes to rest lying down."""
    model = paper_humanoid(q_reference=np.array(DEMO_POSTURE))
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.1034)
    soft = SoftContact.of_model(model)
    # the default integrator accuracy (rtol 1e-10); a 3.5 s fall in about a minute (its sliding soles
    # on the compiled kernel: docs/kernel-slip.md)
    sim = Simulator(model, obj, q, v, soft=soft, friction=Friction())
    ev0_ground = obj.motion.at(0.0).p[2]
    data = model.pin_model.createData()
    scale = soft.penetration_scale()
    worst = []

    def check(ev):
        pin.forwardKinematics(model.pin_model, data, ev.q)
        centres = soft.sphere_centers(data)
        below = -((centres - ev.obj.p) @ ev.obj.R[:, 2])  # depth of each centre below the surface
        worst.append((float(np.max(below - soft.radius)), ev.t, soft.links[int(np.argmax(below - soft.radius))]))

    t_end = 3.5  # the creep of regularised friction has settled (at 3 s the reactions are 1.4e-3 off the weight)
    # the budget only stops a hang (3x this run's wall on an idle machine); the crawl test is the check
    sim.advance(t_end, sample_times=np.arange(0.01, t_end + 1e-9, 0.01), on_sample=check, stop=Crawl(1800.0))
    assert sim.stopped is None and sim.t == t_end, sim.stopped
    # depths of every sphere, the soles' own corner spheres included (a rigid sole sinking
    # without touching down would show too); while it falls: no deeper than one sphere storing
    # the whole fall's energy (the mass centre's height above the support, at most, all into one
    # sphere: 5 cm here; measured 9 mm)
    com_height = pin.centerOfMass(model.pin_model, data, q)[2] - ev0_ground
    bound = soft.impact_penetration_bound(com_height)
    assert max(worst)[0] < bound, (max(worst), bound)
    # at rest: no deeper than one sphere carrying the whole weight (3.8 mm; measured 1.6 mm)
    assert worst[-1][0] < scale, (worst[-1], scale)
    ev = sim.current()
    kinetic = 0.5 * ev.v @ ev.H @ ev.v
    m = model.total_mass
    assert kinetic < 1e-3 * m * g * 0.01, kinetic  # at rest: below the work of the weight over 10 um
    pm = model.pin_model
    pin.forwardKinematics(pm, data, ev.q)
    torso_com = data.oMi[1].act(pm.inertias[1].lever)  # joint 1: the free flyer, the torso (trunk)
    assert torso_com[2] < 0.3, torso_com  # lying
    # at rest the reactions (rigid soles and soft spheres) carry the weight: 1e-3 relative
    f, _ = total_reaction(ev, ev.obj.p)
    assert np.linalg.norm(f - np.array([0.0, 0.0, m * g])) < 1e-3 * m * g, f


@pytest.mark.slow
def test_the_papers_demonstration_runs_on_past_its_end_to_lying_at_rest():
    """paper-fall: the demonstration with soft contact for every body part: the same log as
    paper-drop's pinned one until a sphere first touches (1.138 s; to 1e-9 s), then on: it lands,
    lies at rest on the support, and no sample has a sphere deeper than one sphere storing the
    whole fall's energy (`impact_penetration_bound`, the mass centre's height: 5.4 cm), or, at
    rest, deeper than one sphere carrying the whole weight (3.8 mm)."""
    from flier_model import reference
    from flier_model.scenarios import scenario

    def lowest_corner(model, data, ev):  # no sole corner below the floor (the support region's rule)
        n = ev.obj.R[:, 2]
        return {"lowest_corner": float(min(np.min((f.p_corners - ev.obj.p) @ n) for f in ev.feet))}

    fall = replace(scenario("paper-fall"), extra=lowest_corner)
    result = fall.run(dt=0.01, progress=False)
    assert result.stop_reason == "end time reached", result.stop_reason
    pinned = [p for p in reference.read(reference.path_of("paper-drop"))
              if p.quantity.startswith("event[") and p.value < 1.135]
    assert len(pinned) == 15
    assert [round(e.t, 9) for e in result.events[:len(pinned)]] == [round(p.value, 9) for p in pinned]
    # the corners a rigid contact holds sit at -1e-12 m (the touch hysteresis); free corners of a
    # sole over no support are caught by their spheres (measured: -4.9e-12 m at worst, at 0.57 s)
    assert min(r["lowest_corner"] for r in result.rows) > -1e-9
    soft = fall.soft
    pm = fall.model.pin_model
    com_height = pin.centerOfMass(pm, pm.createData(), fall.q)[2]
    bound = soft.impact_penetration_bound(com_height)
    deepest = max(r["soft.penetration"] for r in result.rows)
    assert 0.005 < deepest < bound, (deepest, bound)  # it did land on its spheres
    last = result.rows[-1]
    assert last["soft.penetration"] < soft.penetration_scale()
    assert last["fallen"] == 1 and last["com.z"] < 0.3   # lying
    m = fall.model.total_mass
    assert last["energy.kinetic"] < 1e-3 * m * g * 0.01   # at rest: below the weight's work over 10 um


def _restarted_every(sim, dt: float, t_end: float) -> None:
    """Advance in steps of dt, each restarting the integration (a co-simulation step's new inputs)."""
    while sim.t < t_end - 1e-12:
        sim.set_object(sim.obj)
        sim.advance(min(sim.t + dt, t_end))


@pytest.mark.parametrize("configured", [False, True], ids=["handed-off", "configured"])
def test_a_sole_handed_to_compliant_contact_comes_back_to_rigid_contact_at_rest(configured):
    """The box on rigid contact with friction, its sole handed to compliant contact at t = 0 (a
    planted hand-off, as the automaton makes for Painleve's paradox): it sinks onto its corner
    spheres, and at the first restart 0.1 s or more later where it rests on them (every corner
    slower than 0.01 m/s) it is back on rigid contact, lifted onto the surface by the spheres'
    penetration at that instant (the "rigid" entry), and from there the rigid contact's statics
    hold: normal force m g, the box centre at half its height, no corner below the surface. A sole
    compliant by the simulator's settings (compliant_soles) stays on its spheres, at the law's
    static penetration."""
    box = rigid_box(**BOX)
    law = SoftContactLaw(dissipation=20.0)
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=0.0)
    sim = Simulator(box, obj, q, v, soft=SoftContact.of_model(box, law), friction=Friction(static=0.6, kinetic=0.5),
                    compliant_soles=SOLE if configured else frozenset())
    if not configured:
        assert sim.contacts[0] is not None
        sim.automaton._resolve_paradox(0, sim.contacts[0], "planted hand-off", kind="painleve")
        assert sim.contacts == [None] and sim.compliant == SOLE
    _restarted_every(sim, 0.01, 0.6)
    m = box.total_mass
    back = [e for e in sim.events if e.kind == "rigid"]
    ev = sim.current()
    if configured:
        assert not back and sim.compliant == SOLE
        assert abs(ev.soft.penetration - law.static_penetration(m * g / 4)) < 1e-8
        return
    assert len(back) == 1 and back[0].t >= 0.1 - 1e-9, [(e.t, e.detail) for e in back]
    # lifted by the penetration it had sunk to: of the order of the static one (it still rocks)
    delta = law.static_penetration(m * g / 4)
    assert 0.5 * delta < back[0].detail["lifted"] < 2.0 * delta
    assert sim.compliant == frozenset() and sim.contacts[0].character.name == "FULL"
    assert ev.reactions[0].normal == pytest.approx(m * g, rel=1e-9)
    assert abs(sim.q[2] - BOX["height"] / 2) < 1e-9
    assert np.min(ev.gaps[0]) > -1e-9
