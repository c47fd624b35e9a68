"""The compiled kernel with slipping contacts (friction.py's slip rows, kernel.cpp's slip_rows)
against the Python reference (dynamics.evaluate with friction.StickSlip), and whole sliding runs
with the kernel's steps against scipy's and against the reference's evaluations.

The states are test_kernel.py's (random joints, orientation, a tilted object still or moving
with random velocity and acceleration, anchors moved off the pose), with its tolerance: 1e-12 of
each quantity's scale, or 64 times the round-off floor of that state. Each slipping contact gets
a slip velocity w = (u_x, u_y, rho omega_n) that takes each branch of friction.slip_direction:
    coulomb    the state's own |w| (~0.5 m/s), a random stored direction d: the direction w / |w|
    reversed   d = -w / |w|: reversed past the stop, the friction keeps opposing d
    blend      |w| = 1.5 BLEND_SPEED along a random direction, d random: the blend of w and d
    rest       w = 0 (a slip from rest): the direction d
(the joint velocities are moved so that every slipping contact has its w at once).
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest
from test_kernel import _check, compare, make_contacts, random_state

from flier_model.contact import SoleContact, constraint_rows
from flier_model.dynamics import kinematics
from flier_model.friction import BLEND_SPEED, Friction, StickSlip, contact_radius, tangential, torsion_row
from flier_model.kernel import KernelUnavailable, NativeKernel
from flier_model.models import paper_humanoid, rigid_box, talos_reduced
from flier_model.soft_contact import SoftContact

FRICTION = Friction(0.6, 0.5)
FACTORIES = {
    "paper_humanoid": paper_humanoid,
    "talos_reduced": talos_reduced,
    "rigid_box": lambda: rigid_box(length=0.3, width=0.2, height=0.1, mass=5.0),
}
# per sole: (corner set or None, slipping?)
SINGLE = {
    "full": [(frozenset(range(4)), True)],
    "front-edge": [(frozenset([0, 1]), True)],   # runs along the sole's y: rho = width / 4
    "side-edge": [(frozenset([1, 2]), True)],    # along x: rho = length / 4
    "corner": [(frozenset([2]), True)],
}
DOUBLE = {
    "full-slip+full-slip": [(frozenset(range(4)), True), (frozenset(range(4)), True)],
    "full-slip+full-stick": [(frozenset(range(4)), True), (frozenset(range(4)), False)],  # 9 rows: the SVD
    "edge-slip+corner-slip": [(frozenset([1, 2]), True), (frozenset([3]), True)],
    "full-stick+edge-slip": [(frozenset(range(4)), False), (frozenset([3, 0]), True)],
}
HOW = ("coulomb", "reversed", "blend", "rest")


@pytest.fixture(scope="module")
def setups():
    out = {}
    for name, factory in FACTORIES.items():
        model = factory()
        soft = SoftContact.of_model(model)
        mode = StickSlip(model, FRICTION)
        try:
            out[name] = (model, soft, mode, NativeKernel(model, soft, (mode,)))
        except KernelUnavailable as exc:
            pytest.fail(f"the kernel must build on a machine that runs the suite: {exc}")
    return out


def _unit(x):
    return x / np.linalg.norm(x)


def slipping_state(model, mode, q, v, obj, contacts, slips, how, rng):
    """(v, contacts): the slipping soles' contacts with their stored direction, and v moved so that
    their slip velocities are as `how` says (see the module's docstring)."""
    feet = kinematics(model, model.pin_model.createData(), q, v)
    chosen = [i for i, c in enumerate(contacts) if c is not None and slips[i]]
    if how in ("blend", "rest"):
        sel_J, sel_err = [], []
        for i in chosen:
            c = contacts[i]
            rows = constraint_rows(feet[i], c, obj, v)
            rho = contact_radius(c, model.soles[i])
            k = torsion_row(c, rows)
            idx = [0, 1] + ([k] if k is not None else [])
            scale = np.array([1.0, 1.0, rho][:len(idx)])
            w = tangential(c, rows.s_dot, rho)
            target = 1.5 * BLEND_SPEED * _unit(rng.normal(size=len(w))) if how == "blend" else np.zeros(len(w))
            sel_J.append(scale[:, None] * rows.J[idx])
            sel_err.append(target - w)
        v = v + np.linalg.lstsq(np.vstack(sel_J), np.concatenate(sel_err), rcond=None)[0]
        feet = kinematics(model, model.pin_model.createData(), q, v)
    out = list(contacts)
    for i in chosen:
        c = contacts[i]
        rows = constraint_rows(feet[i], c, obj, v)
        w = tangential(c, rows.s_dot, contact_radius(c, model.soles[i]))
        if how == "blend":
            assert abs(np.linalg.norm(w) - 1.5 * BLEND_SPEED) < 1e-9
        elif how == "rest":
            assert np.linalg.norm(w) < 1e-12
        d = -_unit(w) if how == "reversed" else _unit(rng.normal(size=len(w)))
        out[i] = SoleContact(c.corners, c.anchor_p, c.anchor_R, slip=tuple(float(x) for x in d))
    return v, out


def check_slipping(setup, sets, how, moving, seed, what, repeats=2):
    model, soft, mode, kernel = setup
    rng = np.random.default_rng(zlib.crc32(seed.encode()))
    for _ in range(repeats):
        q, v, tau, obj = random_state(model, soft, rng, moving=moving)
        contacts = make_contacts(model, q, v, obj, [s for s, _ in sets], rng)
        v, contacts = slipping_state(model, mode, q, v, obj, contacts, [slip for _, slip in sets], how, rng)
        errs, tol, ref, got = compare(model, soft, kernel, q, v, tau, obj, contacts, modes=(mode,))
        assert got.source == "kernel"
        for i, (c, (_, slip)) in enumerate(zip(contacts, sets)):
            rr, rk = ref.rows[i], got.rows[i]
            assert (rr.expand is not None) == slip == (rk.expand is not None), (what, i)
            if not slip:
                continue
            assert f"rows{i}.expand" in errs  # E and G = E^T J compared (test_kernel._errors)
            if how in ("reversed", "rest"):  # the direction is d itself (at rest: to |w| / BLEND_SPEED ~ 1e-9)
                d = np.asarray(c.slip)
                col = rk.expand[:, 0]
                atol = 1e-14 if how == "reversed" else 1e-7
                assert np.allclose(-col[:2] / FRICTION.kinetic, d[:2], rtol=0, atol=atol)
        _check(errs, tol, what)


@pytest.mark.parametrize("moving", [False, True], ids=["still", "moving"])
@pytest.mark.parametrize("how", HOW)
@pytest.mark.parametrize("contact", sorted(SINGLE))
@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_one_slipping_sole_kernel_against_reference(setups, name, contact, how, moving):
    check_slipping(setups[name], SINGLE[contact], how, moving, f"{name} {contact} {how} {moving}",
                   f"{name} {contact} {how} {'moving' if moving else 'still'}")


@pytest.mark.parametrize("how", HOW)
@pytest.mark.parametrize("contact", sorted(DOUBLE))
@pytest.mark.parametrize("name", ["paper_humanoid", "talos_reduced"])
def test_two_soles_one_or_both_slipping_kernel_against_reference(setups, name, contact, how):
    check_slipping(setups[name], DOUBLE[contact], how, True, f"{name} {contact} {how}", f"{name} {contact} {how}")


# -- whole sliding runs --------------------------------------------------------------------------
def _box_across_the_incline(spin: float = 0.0, **settings):
    """test_friction_solve's box sliding across an incline (mu = tan(theta)), turning downhill,
    spinning at `spin` rad/s about the incline's normal at the start; the incline a still object
    (the kernel's stepper follows a still object or a second-order hold)."""
    import math

    from flier_model.objects import ContactObject, StillObject
    from flier_model.simulator import Settings, Simulator, place_on_object

    theta = 0.3
    box = rigid_box(length=0.3, width=0.3, height=0.1, mass=2.0)
    obj = ContactObject(StillObject(rpy=(theta, 0.0, 0.0)))
    q, v = place_on_object(box, obj, height=0.0)
    v[:3] = [1.0, 0.0, 0.0]  # body axes = deck axes: across the slope
    v[5] = spin
    return Simulator(box, obj, q, v, friction=Friction(math.tan(theta), math.tan(theta)),
                     settings=Settings(**settings))


def _same_run(a, b, tol, t_tol=1e-9):
    assert [(e.kind, e.sole) for e in a.events] == [(e.kind, e.sole) for e in b.events]
    assert all(abs(x.t - y.t) < t_tol for x, y in zip(a.events, b.events)), (a.events, b.events)
    scale = np.max(np.abs(np.concatenate([a.q, a.v]))) + 1.0
    assert np.max(np.abs(np.concatenate([a.q - b.q, a.v - b.v]))) < tol * scale


def _runs(make, t_end, variants):
    out = {}
    for key, settings in variants.items():
        sim = make(**settings)
        sim.advance(t_end)
        out[key] = sim
    return out


@pytest.mark.parametrize("spin", [0.0, 3.0], ids=["sliding", "sliding-and-spinning"])
def test_box_sliding_run_kernel_steps_against_scipys_and_the_reference(spin):
    """1 s of the box sliding and turning downhill (turn events re-solve its stored direction), and
    spinning (the friction's torsion column acts): the kernel's C++ steps (stepper "auto"), scipy's
    steps of the kernel's evaluations (stepper "python") and the reference's evaluations (kernel
    "python"): the same events and final state to 1e-9 of its scale (rtol 1e-10; the runs differ
    by round-off)."""
    from functools import partial

    runs = _runs(partial(_box_across_the_incline, spin), 1.0, {"auto": {}, "scipy": {"stepper": "python"},
                                                               "reference": {"kernel": "python"}})
    auto = runs["auto"]
    assert auto.contacts[0].slip is not None and auto.events and {e.kind for e in auto.events} == {"slip"}
    assert auto._run.integrator.solver._stepper is not None  # the kernel steps the sliding segment
    assert auto.current().source == "kernel" and runs["reference"].current().source == "reference"
    _same_run(runs["scipy"], auto, 1e-9)
    _same_run(runs["reference"], auto, 1e-9)


def test_box_sliding_on_the_turning_tilted_deck_by_kernel_steps_follows_the_oracle():
    """test_rotating_deck_slide's box on the tilted deck turning about the vertical, its origin
    accelerating, as a second-order hold (the same motion exactly: R = exp(W s e_z) Ry(BETA)), so
    the kernel takes the steps of the whole slide: against that file's deck-frame oracle (a point
    mass with the fictitious forces, scipy's solve_ivp) to 1e-9 m, and against scipy's steps."""
    import pinocchio as pin
    from test_rotating_deck_slide import A0, BETA, BOX, MU_K, MU_S, P0, PLACE, SAMPLES, T_END, V0, W, deck, oracle

    from flier_model.objects import ContactObject, SecondOrderHold
    from flier_model.simulator import Settings, Simulator, place_on_object

    box = rigid_box(**BOX)
    fid = box.sole_frame_ids[0]

    def make(**settings):
        obj = ContactObject(SecondOrderHold(0.0, P0, (0.0, BETA, 0.0), V0, (0.0, 0.0, W), A0, (0.0, 0.0, 0.0)))
        q, v = place_on_object(box, obj, height=0.0, **PLACE)
        return Simulator(box, obj, q, v, friction=Friction(MU_S, MU_K),
                         settings=Settings(rtol=1e-12, atol=1e-13, **settings))

    data = box.pin_model.createData()

    def sole_in_deck(t, q_):
        pin.framesForwardKinematics(box.pin_model, data, q_)
        kin = deck(t)
        return kin.R.T @ (data.oMf[fid].translation - kin.p)

    runs = {}
    for key, settings in (("auto", {}), ("scipy", {"stepper": "python"})):
        sim = make(**settings)
        x0 = sole_in_deck(0.0, sim.q)
        got = []
        sim.advance(T_END, sample_times=SAMPLES, on_sample=lambda ev: got.append(sole_in_deck(ev.t, ev.q)))
        assert [e.kind for e in sim.events] == ["slip"]
        runs[key] = sim
        err = np.max(np.linalg.norm(np.array(got)[:, :2] - oracle(x0, BOX["height"] / 2, SAMPLES), axis=1))
        assert err < 1e-9, (key, err)
    assert runs["auto"]._run.integrator.solver._stepper is not None
    _same_run(runs["scipy"], runs["auto"], 1e-9)


RAMP_MU = 0.01  # test_friction_solve's ramp with a slipperier deck: the soles slip at 1.98 s, not 3.94 s


def ramp_humanoid(**settings):
    """test_friction_solve's ramp: the paper humanoid, every joint at zero, both soles flat, k = 3000,
    b = 60 (arms 20, 5), soft contact of the body, mu_s = mu_k = RAMP_MU, a deck whose fore-aft
    acceleration ramps at 0.1 m/s^3 from t = 1 s."""
    from test_friction_solve import JERK, RAMP_START

    from flier_model.objects import ContactObject, polynomial_motion
    from flier_model.simulator import Settings, Simulator, place_on_object

    model = paper_humanoid(q_reference=np.zeros(18))
    k, b = np.full(18, 3000.0), np.full(18, 60.0)
    k[14:], b[14:] = 20.0, 5.0
    obj = ContactObject(polynomial_motion(jerk=np.array([JERK, 0.0, 0.0]), t0=RAMP_START))
    q, v = place_on_object(model, obj, t=RAMP_START)
    return Simulator(model, obj, q, v, t=RAMP_START, k=k, b=b, friction=Friction(RAMP_MU, RAMP_MU),
                     soft=SoftContact.of_model(model), settings=Settings(**settings))


@pytest.mark.slow
def test_humanoid_ramp_past_both_soles_slipping_kernel_against_reference():
    """The ramp until 0.2 s after both soles slip, evaluated by the kernel and by the reference
    (the deck's cubic motion is not a hold, so scipy steps both): the same events (both soles slip
    at one instant, at a = mu_s g) and final state to 1e-8 of its scale. The slip's time to 1e-7 s:
    its function mu_s F_n - |f| falls at only F_n jerk / g ~ 1.5 N/s, so the runs' difference at
    the integrator's rtol (1e-10) of the 150 N reactions moves it by ~1e-8 s (measured 1.1e-8 s)."""
    from test_friction_solve import JERK, RAMP_START

    from flier_model.spatial import GRAVITY

    t_slip = RAMP_START + RAMP_MU * GRAVITY / JERK
    runs = _runs(ramp_humanoid, t_slip + 0.2, {"auto": {}, "reference": {"kernel": "python"}})
    for sim in runs.values():
        assert [e.kind for e in sim.events] == ["slip", "slip"] and all(c.slip is not None for c in sim.contacts)
        assert sim.events[0].t == sim.events[1].t and abs(sim.events[0].t - t_slip) < 0.05
    assert runs["auto"].current().source == "kernel"
    _same_run(runs["reference"], runs["auto"], 1e-8, t_tol=1e-7)
