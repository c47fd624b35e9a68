"""Impacts with restitution e > 0 (Settings.restitution, the FMU parameter `restitution`).

The law (docs/method.md §3, contact_solve.plastic_impact): the normal row of each hitting sole's target is
multiplied by 1 + e, so the normal velocity of the sole's reference point (sole centre for a
FULL contact, edge midpoint for EDGE, the corner for CORNER) after the impact is -e times the
one before; tangential and rotational rows still go to zero; the hitting soles are released.

Analytic cases:
- a box dropped flat from h: it leaves at e sqrt(2 g h) and rises to e^2 h;
- a pure drop (every hitting row approaches along the normal only): the velocity change is
  (1 + e) times the plastic one, so the kinetic energy lost is (1 - e^2) times the plastic loss
  (e = 1 conserves it);
- the Housner block (half width b, half height h, pivoting on one bottom edge at angular
  velocity w-) slapping onto the other edge: the impulse acts on that edge (EDGE contact,
  free rotation about it), its normal velocity goes from -2 b |w-| to +e 2 b |w-|, its
  tangential velocity stays 0, and the angular momentum about it is conserved. With
  I = m (b^2 + h^2) / 3 and the centre at (b, h) from the edge that gives
      w+ / w- = 1 - 3/2 (1 + e) sin^2(alpha),  alpha = atan(b / h),
  (Housner's 1 - 3/2 sin^2 alpha at e = 0), and the centre's velocity (0, -h w+, -b (2 e w- + w+)).

Tolerances: impact instants are located to ~1e-12 s and free flight is a polynomial that
DOP853 integrates exactly, so the analytic numbers hold to ~1e-11; the block's impact happens
at a tilt of hysteresis / 2b = 5e-12 rad, not 0. Hence 1e-9 (relative, or absolute in m, s, m/s
for quantities of order 0.1..1). Energy comparisons use kinetic energies recomputed here from
Pinocchio's CRBA (1e-9 relative; a solve of the impact equations is exact to ~1e-14).
"""
import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from test_fmu import Slave

from flier_model.automaton import ContactAutomaton
from flier_model.contact import Character
from flier_model.model import GRAVITY
from flier_model.models import bioloid, paper_humanoid, rigid_box
from flier_model.objects import ContactObject
from flier_model.scenarios import scenario
from flier_model.simulator import Settings, Simulator, place_on_object

G = GRAVITY
BOX = dict(length=0.3, width=0.2, height=0.4, mass=5.0)
DROP = 0.1  # m, sole above the support


def settings(e):
    """Restitution e; a run that chatters (a broken restitution law can release a sole with no
    rebound, which re-touches at once) raises after 200 events instead of running for minutes:
    the runs here have at most a few dozen."""
    return Settings(restitution=e, max_events=200)


def kinetic_energy(model, q, v):
    data = model.pin_model.createData()
    M = pin.crba(model.pin_model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return 0.5 * v @ M @ v


def world_velocity(q, v):
    """Linear velocity of the basic body's origin in world axes (Pinocchio's v[:3] is local)."""
    x, y, z, w = q[3:7]
    return pin.Quaternion(w, x, y, z).toRotationMatrix() @ v[:3]


def recording(monkeypatch):
    """Record q at every impact (an impact does not change q), for energies computed here."""
    seen = []
    original = ContactAutomaton._impact

    def impact(self):
        seen.append(self.q.copy())
        original(self)
    monkeypatch.setattr(ContactAutomaton, "_impact", impact)
    return seen


def flat_box(e, height=DROP):
    box = rigid_box(**BOX)
    obj = ContactObject.ground()
    q, v = place_on_object(box, obj, height=height)
    return box, Simulator(box, obj, q, v, settings=settings(e))


# -- a box dropped flat ----------------------------------------------------------------------------

@pytest.mark.parametrize("e", [0.3, 0.5, 0.7, 1.0])
def test_flat_box_leaves_at_e_times_its_impact_speed_and_rises_to_e2_h(e):
    box, sim = flat_box(e)
    v0 = math.sqrt(2 * G * DROP)
    t1 = math.sqrt(2 * DROP / G)
    t_apex = t1 + e * v0 / G
    sim.advance(t_apex)
    assert len(sim.impacts) == 1 and sim.contacts == [None]   # released: it flies
    imp = sim.impacts[0]
    assert abs(imp.t - t1) < 1e-9
    q = sim.q
    before, after = world_velocity(q, imp.v_before), world_velocity(q, imp.v_after)
    assert before[2] == pytest.approx(-v0, rel=1e-9)
    assert after[2] == pytest.approx(e * v0, rel=1e-9)
    assert np.max(np.abs(after[:2])) < 1e-12 and np.max(np.abs(imp.v_after[3:])) < 1e-12
    # apex of the bounce: the sole is e^2 h above the support, at rest
    assert sim.q[2] - BOX["height"] / 2 == pytest.approx(e * e * DROP, abs=1e-9)
    assert abs(world_velocity(sim.q, sim.v)[2]) < 1e-9
    # the second touch-down, a flight of 2 e v0 / g later, at speed e v0, leaves at e^2 v0
    t2 = t1 + 2 * e * v0 / G
    sim.advance(t2 + 1e-4)
    assert len(sim.impacts) == 2 and abs(sim.impacts[1].t - t2) < 1e-9
    assert world_velocity(sim.q, sim.impacts[1].v_before)[2] == pytest.approx(-e * v0, rel=1e-9)
    assert world_velocity(sim.q, sim.impacts[1].v_after)[2] == pytest.approx(e * e * v0, rel=1e-9)


def _paper_drop(e):
    sc = scenario("paper-drop")
    return sc.model, sc.simulator(settings(e))


def _double_support_drop(e, model):
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.1034)
    return model, Simulator(model, obj, q, v, settings=settings(e))


@pytest.fixture(scope="module")
def humanoid():
    return paper_humanoid()


PURE_DROPS = {
    "box": lambda e, hum: flat_box(e),
    "humanoid_both_soles": lambda e, hum: _double_support_drop(e, hum),
    "paper_drop_right_sole": lambda e, hum: _paper_drop(e),
}


@pytest.mark.parametrize("case", sorted(PURE_DROPS))
def test_pure_drop_loses_1_minus_e2_of_the_plastic_loss(case, humanoid, monkeypatch):
    """e = 1 conserves the kinetic energy; the paper drop (one sole, bent knee) keeps the part
    of its energy the sole constraint does not see, the others lose everything when plastic."""
    seen = recording(monkeypatch)
    energies = {}
    for e in (0.0, 0.3, 0.7, 1.0):
        seen.clear()
        model, sim = PURE_DROPS[case](e, humanoid)
        t1 = sim.t + math.sqrt(2 * (0.1034 if case != "box" else DROP) / G)
        sim.advance(t1 + 1e-4)
        assert sim.impacts and abs(sim.impacts[0].t - t1) < 1e-9
        first = [i for i in sim.impacts if i.t == sim.impacts[0].t]   # both soles: one instant
        q = seen[0]
        before = kinetic_energy(model, q, first[0].v_before)
        after = kinetic_energy(model, q, first[-1].v_after)
        energies[e] = (before, after)
        if e > 0:
            assert all(c is None for c in sim.contacts)  # every hitting sole released
    before, plastic_after = energies[0.0]
    plastic_loss = before - plastic_after
    assert plastic_loss > 0.3 * before
    for e, (b, a) in energies.items():
        assert b == pytest.approx(before, rel=1e-12)                  # the same fall
        assert b - a == pytest.approx((1 - e * e) * plastic_loss, abs=1e-9 * before), e
    assert energies[1.0][1] == pytest.approx(energies[1.0][0], rel=1e-9)


# -- the Housner rocking block ---------------------------------------------------------------------

HB, HH = 0.1, 0.3  # half width, half height (m)


def rocking_block(e):
    box = rigid_box(length=0.25, width=2 * HB, height=2 * HH, mass=10.0)
    alpha = math.atan(HB / HH)
    R = pin.rpy.rpyToMatrix(0.6 * alpha, 0.0, 0.0)  # lifted on the left (+y), pivoting on the right edge
    q = box.neutral_q()
    q[:3] = np.array([0.0, -HB, 0.0]) + R @ np.array([0.0, HB, HH])
    q[3:7] = pin.Quaternion(R).coeffs()
    return box, Simulator(box, ContactObject.ground(), q, np.zeros(6), settings=settings(e))


@pytest.mark.parametrize("e", [0.0, 0.3, 0.5, 0.7, 1.0])
def test_rocking_block_slap_with_restitution(e):
    box, sim = rocking_block(e)
    assert sim.contacts[0].character == Character.EDGE
    sim.advance(0.33)  # the first slap is at 0.3256 s; the next one after 0.34 s for every e here
    assert len(sim.impacts) == 1
    imp = sim.impacts[0]
    sin2 = math.sin(math.atan(HB / HH)) ** 2
    w_minus, w_plus = imp.v_before[3], imp.v_after[3]
    assert w_minus < -1.0
    assert w_plus / w_minus == pytest.approx(1 - 1.5 * (1 + e) * sin2, abs=1e-9)
    # the centre's velocity (world = body axes: the block is flat at the slap)
    expected = np.array([0.0, -HH * w_plus, -HB * (2 * e * w_minus + w_plus)])
    assert np.max(np.abs(imp.v_after[:3] - expected)) < 1e-9 * abs(w_minus)
    assert np.max(np.abs(imp.v_after[4:])) < 1e-9 * abs(w_minus)
    # normal velocity of the slapping (left, +y) corners: -e times the approach; the pivot lifts
    corners = [np.array([sx * 0.125, sy * HB, -HH]) for sx in (1, -1) for sy in (1, -1)]

    def normal_velocity(v, c):
        return v[2] + np.cross(v[3:6], c)[2]

    for c in corners:
        if c[1] > 0:
            assert normal_velocity(imp.v_before, c) == pytest.approx(2 * HB * w_minus, rel=1e-9)
            assert normal_velocity(imp.v_after, c) == pytest.approx(-e * 2 * HB * w_minus, abs=1e-9)
        else:
            assert normal_velocity(imp.v_before, c) == pytest.approx(0.0, abs=1e-9)
            assert normal_velocity(imp.v_after, c) >= -1e-12
    # energy: (1 - e^2) of the plastic (Housner) loss, never a gain; I_O = 4/3 m (b^2 + h^2)
    T_minus = 0.5 * 4 / 3 * 10.0 * (HB ** 2 + HH ** 2) * w_minus ** 2
    plastic_loss = T_minus * (1 - (1 - 1.5 * sin2) ** 2)
    flat = box.neutral_q()
    assert kinetic_energy(box, flat, imp.v_before) == pytest.approx(T_minus, rel=1e-9)
    loss = T_minus - kinetic_energy(box, flat, imp.v_after)
    assert loss == pytest.approx((1 - e * e) * plastic_loss, abs=1e-9 * T_minus)
    assert (sim.contacts[0] is None) == (e > 0)


# -- energy never grows --------------------------------------------------------------------------

def _tilted_box(e, _):
    box = rigid_box(**BOX)
    q, v = place_on_object(box, ContactObject.ground(), height=0.05, x=0.1, y=-0.2, orientation=(0.0, 0.12, 0.3))
    return box, Simulator(box, ContactObject.ground(), q, v, settings=settings(e))


def _spinning_box(e, _):
    box = rigid_box(**BOX)
    q, v = place_on_object(box, ContactObject.ground(), height=0.05, orientation=(0.2, -0.15, 0.0))
    v[:6] += [0.3, 0.0, 0.0, 0.5, -1.0, 0.2]
    return box, Simulator(box, ContactObject.ground(), q, v, settings=settings(e))


def _bioloid_drop(e, _):
    model = bioloid()
    q, v = place_on_object(model, ContactObject.ground(), height=0.02)
    return model, Simulator(model, ContactObject.ground(), q, v, settings=settings(e))


# case: (factory, horizon in s). Horizons end before the bounces with e > 0 chatter (see the
# bouncing-box test below), so each run takes well under a second.
ENERGY_CASES = {
    "flat_box": (lambda e, hum: flat_box(e), 0.38),
    "tilted_box": (_tilted_box, 0.45),
    "spinning_box": (_spinning_box, 0.45),
    "rocking_block": (lambda e, hum: rocking_block(e), 0.40),
    "paper_drop": (lambda e, hum: _paper_drop(e), 0.148),
    "bioloid": (_bioloid_drop, 0.07),  # its bounces at e = 1 accumulate after ~0.07 s
}
ENERGY_PARAMS = [(case, e) for case in ENERGY_CASES for e in (0.0, 0.3, 0.7, 1.0)]


@pytest.mark.parametrize("case,e", ENERGY_PARAMS)
def test_kinetic_energy_never_grows_across_an_impact(case, e, humanoid, monkeypatch):
    seen = recording(monkeypatch)
    factory, horizon = ENERGY_CASES[case]
    model, sim = factory(e, humanoid)
    sim.advance(horizon)
    assert len(sim.impacts) >= 1 and len(seen) == len(sim.impacts)
    for q, imp in zip(seen, sim.impacts):
        before, after = kinetic_energy(model, q, imp.v_before), kinetic_energy(model, q, imp.v_after)
        assert after <= before * (1 + 1e-9), f"impact at t = {imp.t} s: {before} J -> {after} J"
        assert imp.energy_lost == pytest.approx(before - after, abs=1e-9 * before)


# -- bounces end ---------------------------------------------------------------------------------

def test_bouncing_box_comes_to_rest_on_the_support():
    box, sim = flat_box(0.5)
    bottom = []
    sim.advance(0.6, sample_times=np.linspace(0.01, 0.6, 60), on_sample=lambda ev: bottom.append(ev.q[2] - 0.2))
    assert min(bottom) > -1e-9, f"the box went {-min(bottom):.3g} m into the support"
    # the bounces (total time 2 e v0 / g / (1 - e) = 0.29 s after the first touch) have ended
    assert sim.stopped is None and sim.t == 0.6
    assert sim.contacts[0] is not None and sim.contacts[0].character == Character.FULL


# -- through the FMUs ----------------------------------------------------------------------------

def test_flier_fmu_restitution_makes_the_humanoid_bounce(fmus):
    """Flier.fmu (the paper drop) with restitution 0.5: right after the touch-down the sole has
    left the support, with the velocities of the library's run."""
    t1 = math.sqrt(2 * 0.1034 / G)
    outs = {}
    for e in (0.0, 0.5):
        s = Slave(fmus["Flier"]).init(restitution=e)
        s.step(0.145)
        s.step(0.001)
        outs[e] = {n: s.get(n) for n in ("right_foot.contact", "impacts", "impact.time", "com.vz", "energy.kinetic")}
        s.close()
    assert outs[0.0]["right_foot.contact"] == 1 and outs[0.5]["right_foot.contact"] == 0
    assert outs[0.5]["impacts"] == 1 and abs(outs[0.5]["impact.time"] - t1) < 1e-9
    model, sim = _paper_drop(0.5)
    sim.advance(0.146)
    ev = sim.current()
    data = model.pin_model.createData()
    pin.centerOfMass(model.pin_model, data, ev.q, ev.v)
    # the FMU takes the library's integrator steps (measured: bit-identical); 1e-9 would still
    # allow a restart at a communication point (rtol 1e-10), and e = 0.5 changes com.vz by 0.15 m/s
    assert outs[0.5]["com.vz"] == pytest.approx(data.vcom[0][2], abs=1e-9)
    assert outs[0.5]["energy.kinetic"] == pytest.approx(kinetic_energy(model, ev.q, ev.v), rel=1e-9)
    assert outs[0.5]["com.vz"] - outs[0.0]["com.vz"] > 0.05


BOX_URDF = """<?xml version="1.0"?>
<robot name="box">
  <link name="box">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.104166666667" ixy="0" ixz="0" iyy="0.104166666667" iyz="0" izz="0.054166666667"/>
    </inertial>
  </link>
</robot>
"""



def build_box_fmu(folder, height: float):
    """Box.fmu of BOX_URDF built by `flier build --urdf` into `folder`, its bottom face the sole,
    its default initial.height `height` m; the path."""
    urdf = folder / "box.urdf"
    urdf.write_text(BOX_URDF)
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "build", "--urdf", str(urdf), "--dest",
                           str(folder), "--sole", "bottom:box:0.3:0.2:0,0,-0.2", "--height", str(height)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return folder / "Box.fmu"

def test_box_fmu_bounces_to_e2_times_the_drop_height(tmp_path):
    """A rigid block through an FMU: `flier build --urdf` of a single 0.3 x 0.2 x 0.4 m, 5 kg box
    with its bottom face as the sole, dropped from 0.1 m with restitution 0.5."""
    e = 0.5
    s = Slave(build_box_fmu(tmp_path, DROP)).init(restitution=e)
    v0, t1 = math.sqrt(2 * G * DROP), math.sqrt(2 * DROP / G)
    s.step(t1 + 0.01)
    assert s.get("impacts") == 1 and s.get("bottom.contact") == 0
    assert abs(s.get("impact.time") - t1) < 1e-9
    # in free flight the apex follows from any point of it: z + vz^2 / (2 g)
    for _ in range(5):
        z, vz = s.get("com.z"), s.get("com.vz")
        assert z + vz * vz / (2 * G) - 0.2 == pytest.approx(e * e * DROP, abs=1e-9)
        s.step(0.02)
    assert s.get("impacts") == 1
    vz_after = s.get("com.vz") + G * (s.t - t1)
    assert vz_after == pytest.approx(e * v0, rel=1e-9)
    s.close()
