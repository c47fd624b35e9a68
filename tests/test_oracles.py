"""The hybrid simulation against analytic results, conservation laws and a second formulation."""
import numpy as np
import pinocchio as pin
import pytest

from flier_model.contact import Character, constraint_rows
from flier_model.dynamics import kinematics, mass_matrix_and_bias
from flier_model.model import GRAVITY
from flier_model.models import bioloid, paper_humanoid, rigid_box
from flier_model.objects import ContactObject, StillObject, polynomial_motion
from flier_model.simulator import JointReference, Simulator, place_on_object
from flier_model.zmp import cop, multibody_gravito_inertial_wrench, total_reaction, zmp

DROP = 0.1034


@pytest.fixture(scope="module")
def humanoid():
    return paper_humanoid()


def drop(model, height=DROP, **kw):
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=height)
    return Simulator(model, obj, q, v, **kw)


def test_free_fall_touches_down_at_the_analytic_instant(humanoid):
    sim = drop(humanoid)
    q0 = sim.q.copy()
    samples = []
    sim.advance(0.14, sample_times=np.linspace(0.01, 0.14, 14), on_sample=lambda ev: samples.append(ev.q))
    for q in samples:
        assert np.max(np.abs(q[7:] - q0[7:])) < 1e-12          # joints at rest
        assert np.max(np.abs(q[[0, 1, 3, 4, 5, 6]] - q0[[0, 1, 3, 4, 5, 6]])) < 1e-12  # only z changes
    sim.advance(0.2)
    touch = [e for e in sim.events if e.kind == "impact"]
    assert abs(touch[0].t - np.sqrt(2 * DROP / GRAVITY)) < 1e-9


def test_plastic_impact_satisfies_19_and_21_momentum_and_carnot(humanoid):
    sim = drop(humanoid)
    sim.advance(0.15)
    imp = sim.impacts[0]
    # rebuild the impact equations at the impact configuration, independently of the solver
    data = humanoid.pin_model.createData()
    H, _ = mass_matrix_and_bias(humanoid, data, sim.q, imp.v_before)
    feet = kinematics(humanoid, data, sim.q, imp.v_before)
    obj = sim.obj.motion.at(imp.t)
    rows = [constraint_rows(fk, c, obj, imp.v_before) for fk, c in zip(feet, sim.contacts) if c is not None]
    J = np.vstack([r.J for r in rows])
    sdot_minus = np.concatenate([r.s_dot for r in rows])
    assert np.max(np.abs(H @ imp.dv - J.T @ imp.raw)) < 1e-10 * max(1, np.abs(J.T @ imp.raw).max())  # (19)
    assert np.max(np.abs(J @ imp.dv + sdot_minus)) < 1e-10                                           # (21)
    assert np.max(np.abs(J @ imp.v_after)) < 1e-10  # restricted relative velocity zero after
    # momentum: change of total linear momentum = total impulse
    def momentum(v):
        pin.computeCentroidalMomentum(humanoid.pin_model, data, sim.q, v)
        return data.hg.linear.copy()
    dp = momentum(imp.v_after) - momentum(imp.v_before)
    assert np.linalg.norm(dp - imp.impulse) < 1e-9 * np.linalg.norm(imp.impulse)
    carnot = 0.5 * imp.dv @ H @ imp.dv
    assert carnot > 0
    assert abs(imp.energy_lost - carnot) < 1e-9 * carnot


def test_full_contact_zmp_equals_cop_reactions_balance_momentum_and_no_drift():
    model = bioloid()
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    n = model.n
    # squat-like motion so that every dynamic term is present
    ref = JointReference(lambda t: model.q_reference + 0.15 * (1 - np.cos(3 * t)) * np.tile([0, -1, 2, -1, 0], 2),
                         lambda t: 0.45 * np.sin(3 * t) * np.tile([0, -1, 2, -1, 0], 2), np.zeros(n))
    sim = Simulator(model, obj, q, v, reference=ref)
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]
    anchors = [c.anchor_p.copy() for c in sim.contacts]
    data = model.pin_model.createData()
    checked = []

    def check(ev):
        p_zmp, p_cop = zmp(model, data, ev), cop(ev)
        assert np.linalg.norm(p_zmp - p_cop) < 1e-9
        f, _ = total_reaction(ev, ev.obj.p)
        F, _ = multibody_gravito_inertial_wrench(model, data, ev.q, ev.v, ev.a, ev.obj.p)
        # sum of reactions = rate of total momentum - m g, momentum rate from Pinocchio's
        # centroidal dynamics (a second formulation)
        pin.computeCentroidalMomentumTimeVariation(model.pin_model, data, ev.q, ev.v, ev.a)
        rate = data.dhg.linear
        assert np.linalg.norm(f - (rate - model.total_mass * model.pin_model.gravity.linear)) < 1e-8
        assert np.linalg.norm(F - f) < 1e-8
        for fk, c, a0 in zip(ev.feet, sim.contacts, anchors):
            assert np.linalg.norm(ev.obj.to_object(fk.p_center) - a0) < 1e-9
        checked.append(ev.t)

    sim.advance(1.0, sample_times=np.linspace(0.05, 1.0, 20), on_sample=check)
    assert len(checked) == 20 and not [e for e in sim.events if e.kind != "settle"]


def test_flight_conserves_angular_momentum_and_com_falls_with_g(humanoid):
    q, v = place_on_object(humanoid, ContactObject.ground(), height=10.0)
    v[:6] = [0.3, -0.2, 1.0, 0.5, 0.2, -0.4]  # tumbling
    n = humanoid.n
    amp = 0.3 * np.ones(n)
    ref = JointReference(lambda t: humanoid.q_reference + amp * np.sin(4 * t),
                         lambda t: 4 * amp * np.cos(4 * t), np.zeros(n))
    sim = Simulator(humanoid, ContactObject.ground(), q, v, reference=ref)
    data = humanoid.pin_model.createData()
    L = []

    def rec(ev):
        pin.computeCentroidalMomentumTimeVariation(humanoid.pin_model, data, ev.q, ev.v, ev.a)
        L.append(data.hg.angular.copy())
        assert np.allclose(data.dhg.linear / humanoid.total_mass, [0, 0, -GRAVITY], atol=1e-9)

    rec(sim.current())
    sim.advance(1.0, sample_times=np.linspace(0.1, 1.0, 10), on_sample=rec)
    L = np.array(L)
    assert np.max(np.linalg.norm(L - L[0], axis=1)) < 1e-8 * np.linalg.norm(L[0])
    assert np.max(np.abs(sim.q[7:] - q[7:])) > 0.1  # the joints did move


def test_box_on_accelerating_object_tips_at_half_base_over_com_height():
    L, W, Hb = 0.2, 0.3, 0.6
    jerk = 0.5  # m/s^3: a slow ramp of the horizontal acceleration
    box = rigid_box(length=L, width=W, height=Hb, mass=4.0)
    obj = ContactObject(polynomial_motion(jerk=(jerk, 0, 0)))
    q, v = place_on_object(box, obj, height=0.0)
    sim = Simulator(box, obj, q, v)
    sim.advance(10.0, stop=lambda ev: 0.5 - abs(ev.q[3]))  # stop once clearly tipped
    edge = [e for e in sim.events if e.kind == "to-edge"][0]
    assert edge.detail["edge"] == "rear"
    a_over_g = jerk * edge.t / GRAVITY
    assert a_over_g == pytest.approx((L / 2) / (Hb / 2), rel=0.01)


def test_housner_rocking_block_angular_velocity_ratio():
    b, h = 0.1, 0.3  # half width, half height
    box = rigid_box(length=0.25, width=2 * b, height=2 * h, mass=10.0)
    alpha = np.arctan(b / h)
    theta0 = 0.6 * alpha
    R = pin.rpy.rpyToMatrix(theta0, 0.0, 0.0)  # lifted on the left, pivoting on the right edge
    pivot = np.array([0.0, -b, 0.0])
    q = box.neutral_q()
    q[:3] = pivot + R @ np.array([0.0, b, h])
    q[3:7] = pin.Quaternion(R).coeffs()
    sim = Simulator(box, ContactObject.ground(), q, np.zeros(6))
    assert sim.contacts[0].character == Character.EDGE
    sim.advance(3.0, stop=lambda ev: len(sim.impacts) < 4 and 1.0 or -1.0)
    expected = 1 - 1.5 * np.sin(alpha) ** 2
    slaps = sim.impacts[:3]
    assert len(slaps) == 3
    for imp in slaps:
        ratio = imp.v_after[3] / imp.v_before[3]
        assert ratio == pytest.approx(expected, abs=1e-6)
        assert imp.energy_lost > 0


def _tilted_box_drop(obj):
    box = rigid_box(length=0.3, width=0.2, height=0.4, mass=5.0)
    q, v = place_on_object(box, obj, height=0.05, x=0.1, y=-0.2, orientation=(0.0, 0.12, 0.3))
    sim = Simulator(box, obj, q, v)
    data = box.pin_model.createData()
    zmps = []
    sim.advance(0.39, sample_times=np.linspace(0.1, 0.39, 11),
                on_sample=lambda ev: zmps.append(zmp(box, data, ev) if any(ev.reactions) else np.zeros(2)))
    return [(e.t, e.kind, e.after) for e in sim.events], np.array(zmps)


def test_frame_invariance_rotated_translated_and_moving_object():
    ev_ref, zmp_ref = _tilted_box_drop(ContactObject.ground())
    assert len([e for e in ev_ref if e[1] == "impact"]) >= 2
    cases = [ContactObject(StillObject(position=(1.0, 2.0, 0.3), rpy=(0.0, 0.0, 0.7))),
             ContactObject(polynomial_motion(position=(-0.5, 0.2, 0.1), velocity=(0.5, -0.3, 0.2), rpy=(0, 0, -0.4)))]
    for obj in cases:
        events, zmps = _tilted_box_drop(obj)
        assert [e[1:] for e in events] == [e[1:] for e in ev_ref]
        assert max(abs(a[0] - b[0]) for a, b in zip(events, ev_ref)) < 1e-9
        assert np.nanmax(np.abs(zmps - zmp_ref)) < 1e-9


def test_urdf_humanoid_stands_in_double_support_with_zmp_equal_to_cop():
    from flier_model.models import talos_reduced
    model = talos_reduced()
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    sim = Simulator(model, obj, q, v, k=np.full(model.n, 2000.0), b=np.full(model.n, 50.0))
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]
    data = model.pin_model.createData()
    diffs = []
    sim.advance(0.2, sample_times=[0.05, 0.1, 0.2],
                on_sample=lambda ev: diffs.append(np.linalg.norm(zmp(model, data, ev) - cop(ev))))
    assert len(diffs) == 3 and max(diffs) < 1e-9
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]


@pytest.mark.parametrize("factory", ["paper_humanoid", "bioloid", "talos_reduced"])
def test_gravito_inertial_wrench_by_rnea_equals_the_link_by_link_sum(factory):
    """The ZMP's gravito-inertial wrench from Pinocchio's RNEA (the free-flyer joint's torques)
    equals the link-by-link sum of docs/method.md §4 at random states (1e-12 relative: two
    orderings of the same sums)."""
    import flier_model.models as models
    from flier_model.zmp import gravito_inertial_wrench, multibody_gravito_inertial_wrench

    model = getattr(models, factory)()
    pm = model.pin_model
    data = pm.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq))
        v, a, point = rng.normal(size=pm.nv), rng.normal(size=pm.nv), rng.normal(size=3)
        F, n = multibody_gravito_inertial_wrench(model, data, q, v, a, point)
        F_ref, n_ref = gravito_inertial_wrench(pm, data, q, v, a, point)
        assert np.max(np.abs(F - F_ref)) < 1e-12 * np.max(np.abs(F_ref))
        assert np.max(np.abs(n - n_ref)) < 1e-12 * np.max(np.abs(n_ref))
