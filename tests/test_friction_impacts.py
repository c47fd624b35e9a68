"""Impacts of sliding soles (issue 19, item 5): the contact set and the friction modes of an
impact chosen together (contact_solve.consistent_impact, Moreau's law on the friction ellipsoid).

A box sliding on its front edge slaps down flat: rigid-body mechanics gives its velocity after the
impact (the normal impulse stops the fall, the friction impulse mu_k P_n the slide, or the slide
stops inside the static cone), the energy it loses and when it then sticks. The paper humanoid's
drop with swinging joints and friction on (the run that was handed to compliant contact at
0.2405 s) runs on with rigid contact, through the library and through fmpy on Flier.fmu.
"""
import numpy as np
import pinocchio as pin
import pytest
from test_fmu import Slave
from test_outputs import SWING

from flier_model.contact import corner_gaps
from flier_model.friction import Friction, contact_radius, stick_margin
from flier_model.models import paper_humanoid, rigid_box
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT, DEMO_POSTURE
from flier_model.objects import ContactObject
from flier_model.simulator import Simulator, place_on_object, support_under_sole
from flier_model.soft_contact import SoftContact
from flier_model.spatial import GRAVITY as g

LENGTH, WIDTH, HEIGHT, MASS = 0.4, 0.3, 0.2, 2.0
MU_S, MU_K = 0.5, 0.4
TILT, PITCH_RATE = 0.01, 2.0  # rad, rad/s: the rear edge comes down in about 5 ms


def slapping_box(slide_speed: float) -> Simulator:
    """The box on its front edge, tilted TILT (rear up), turning about that edge at PITCH_RATE
    (rear down) while the edge slides forward at slide_speed."""
    box = rigid_box(length=LENGTH, width=WIDTH, height=HEIGHT, mass=MASS)
    ground = ContactObject.ground()
    q, v = place_on_object(box, ground, orientation=(0.0, TILT, 0.0), height=0.0)
    R = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
    front_edge = q[:3] + R @ np.array([LENGTH / 2, 0.0, -HEIGHT / 2])
    w = np.array([0.0, -PITCH_RATE, 0.0])
    v[:3] = R.T @ (np.array([slide_speed, 0.0, 0.0]) + np.cross(w, q[:3] - front_edge))  # body axes, at the centre
    v[3:6] = R.T @ w
    return Simulator(box, ground, q, v, friction=Friction(MU_S, MU_K))


@pytest.mark.parametrize("slide_speed, slides_on", [(2.0, True), (0.1, False)], ids=["slides-on", "sticks"])
def test_box_slapping_flat_while_sliding_on_its_edge_takes_the_friction_impulse_of_moreaus_law(slide_speed,
                                                                                                 slides_on):
    """With u the forward and w the vertical velocity of the centre and b the pitch rate before the
    slap: after it the box is flat (w = b = 0, the normal impulse m |w|), sliding at u - mu_k |w|
    (kinetic friction impulse mu_k m |w|), or at rest if |u| <= mu_s |w| (the sticking impulse
    inside the cone; the edge stopped sliding before the slap here). It loses
    m (u^2 + w^2) / 2 + I b^2 / 2 - m u_after^2 / 2, I = m (L^2 + H^2) / 12, and a sliding box then
    sticks after u_after / (mu_k g)."""
    sim = slapping_box(slide_speed)
    sim.advance(1.0)
    assert sim.stopped is None, sim.stopped
    assert len(sim.impacts) == 1, [e.describe() for e in sim.events]
    record = sim.impacts[0]
    # the box is flat at the slap (its rear corners' gap is 1e-12 m): body axes are world axes to 1e-11
    u, _, w, _, b, _ = record.v_before
    assert w < -0.4 and b < -2.0 and (u > 1.7 if slides_on else abs(u) < MU_S * abs(w))
    u_after = u - MU_K * abs(w) if slides_on else 0.0
    np.testing.assert_allclose(record.v_after, [u_after, 0, 0, 0, 0, 0], atol=1e-9)
    inertia = MASS * (LENGTH ** 2 + HEIGHT ** 2) / 12
    lost = 0.5 * MASS * (u * u + w * w) + 0.5 * inertia * b * b - 0.5 * MASS * u_after ** 2
    assert record.energy_lost == pytest.approx(lost, rel=1e-9)
    (force, _), = record.sole_impulses.values()
    assert force[2] == pytest.approx(MASS * abs(w), rel=1e-9)
    if slides_on:
        assert force[0] == pytest.approx(-MU_K * MASS * abs(w), rel=1e-9)
        sticks = [e.t for e in sim.events if e.kind == "stick"]
        assert sticks == [pytest.approx(record.t + u_after / (MU_K * g), abs=1e-9)], [e.describe() for e in sim.events]
    else:
        assert abs(force[0]) <= MU_S * force[2]
        assert np.linalg.norm(sim.v) < 1e-9


def swinging_drop() -> Simulator:
    """The paper humanoid's demonstration drop (its posture, gains and height, the support under
    the right sole) with test_outputs.SWING's joint rates at t0, friction (mu_s 0.6, mu_k 0.5)
    and soft contact on: Flier.fmu's defaults."""
    model = paper_humanoid(q_reference=DEMO_POSTURE)
    ground = ContactObject.ground()
    dq = np.zeros(model.n)
    for name, rate in SWING.items():
        dq[int(name[len("initial.dq["):-1]) - 1] = rate
    q, v = place_on_object(model, ground, dq=dq, height=DEMO_DROP_HEIGHT)
    obj = ContactObject(ground.motion, support_under_sole(model, q, ground, "right_foot"))
    return Simulator(model, obj, q, v, soft=SoftContact.of_model(model), friction=Friction())


SWING_END = 1.2  # s: past the slide on the front edge (0.2003 s), its slap down flat (0.2405 s), the
#                  slip on the front-left corner (0.996 s), the lift-off and the re-touches (1.18 s)


@pytest.mark.slow
def test_swinging_joints_drop_with_friction_goes_on_with_rigid_contact():
    """Through its slide, the slap of its sliding sole and the rest: no sole handed to compliant
    contact, no impact repeated at one instant, every impact pushing (normal impulse >= 0) and
    losing energy with its impulse inside the friction cone, no corner below the support, every
    sticking sole inside its static cone."""
    sim = swinging_drop()
    friction = Friction()
    weight = sim.model.total_mass * g
    worst = {"depth": 0.0, "cone": 0.0}

    def check(ev):
        for i, c in enumerate(ev.contacts):
            fk = ev.feet[i]
            inside = [sim.obj.support.contains(ev.obj.to_object(p)) for p in fk.p_corners]
            gaps = corner_gaps(fk, ev.obj)
            worst["depth"] = max(worst["depth"], max((-gaps[k] for k in range(4) if inside[k]), default=0.0))
            if c is not None and c.slip is None:
                margin = stick_margin(c, ev.reactions[i].F, friction, contact_radius(c, sim.model.soles[i]))
                worst["cone"] = max(worst["cone"], -margin)

    status = sim.advance(SWING_END, sample_times=np.arange(0.001, SWING_END, 0.001), on_sample=check)
    assert status.time == SWING_END and sim.stopped is None, status
    kinds = [e.kind for e in sim.events]
    assert not sim.compliant and not {"compliant", "painleve", "stop"} & set(kinds), \
        [e.describe() for e in sim.events]
    assert {"slip", "stick", "impact"} <= set(kinds)  # it slid on rigid contact, and stuck again
    times = [r.t for r in sim.impacts]
    assert all(b - a > 1e-9 for a, b in zip(times, times[1:])), times  # each impact consistent at once
    for r in sim.impacts:
        assert r.energy_lost >= -1e-12, (r.t, r.energy_lost)
        for force, _ in r.sole_impulses.values():  # object axes: pushing, inside the static cone
            assert force[2] >= -1e-12 and np.hypot(*force[:2]) <= friction.static * force[2] + 1e-12, (r.t, force)
    assert worst["depth"] < 1e-9, worst   # measured: 7.5e-13 m (within the touch hysteresis, 1e-12 m)
    assert worst["cone"] < 1e-9 * weight, worst  # measured: every sample inside, by 0.9 N at least


@pytest.mark.slow
def test_fmu_swinging_joints_drop_with_friction_keeps_its_sole_rigid(fmus):
    """The same drop through fmpy on Flier.fmu (friction on by default), 5 ms steps to 0.6 s: from
    the landing on, the right sole is in rigid contact (no sphere of the body touches, which a
    compliant sole's corner spheres would), with a slip while it slides and flat at the end."""
    s = Slave(fmus["Flier"]).init(**SWING)
    slipped = False
    h = 0.005
    while s.t < 0.6 - 1e-9:
        s.step(h)
        out = s.outputs()
        assert out["soft.contacts"] == 0, (s.t, out["soft.contacts"])
        if s.t > 0.15:
            assert out["right_foot.contact"] in (1, 2, 3), (s.t, out["right_foot.contact"])
        slipped |= out["right_foot.slip"] == 1
    assert slipped and out["right_foot.contact"] == 1 and out["right_foot.slip"] == 0
    assert out["right_foot.fz"] > 0
    s.close()
